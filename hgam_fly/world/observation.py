"""Observations: one function turns a UAV's local perception into the actor's input.

The same encoder runs in the batched env (perception computed from the world's arrays) and in a
flying agent (perception assembled from MAVLink telemetry, the mission payload and the team
relay). Its layout is fixed by an :class:`ObservationSpec` (names, slices, normalisation) that is
derived from the profile and written into every exported policy's manifest.

Perception of one UAV (inputs of :func:`encode_muav` / :func:`encode_cuav`):

- own state: position ``(2,)``, velocity ``(2,)`` in units per step, episode time ``t`` (steps);
  for a MUAV its energy ``(remaining, charged, consumed)`` in battery units;
- lasers ``(N,)``: ranges in units, already clipped at the view range;
- the other UAVs it knows of (from the relay): positions ``(K, 2)``, velocities ``(K, 2)``,
  battery fractions ``(K,)`` (1 for CUAVs, whose energy is not modelled), roles ``(K,)`` (0 MUAV,
  1 CUAV) and a validity mask ``(K,)``. Only those within the view range are encoded;
- PoIs it knows of: positions ``(P, 2)``, remaining data ``(P,)``, validity ``(P,)``. Only PoIs
  with data left and within the view range are encoded;
- the team's coverage map ``(G, G)`` bool, indexed ``[ix, iy]``: cells some MUAV has been in,
  kept on board from the team's shared positions;
- a CUAV also gets the team's MUAV states (energy remaining and charged, position), shared over
  the team link, which the paper makes global ("a global communication link covering the entire
  workspace"). Local view limits lasers, PoIs and neighbours, not this radio link.

The encoder also yields the HGAM actor's local graph, in one of two layouts
(``observation.layout`` of the profile):

- ``slots``: features of the closest MUAV and the closest CUAV in view (``(2, Dn)``, the
  neighbour features below) and a mask of which exist; the observation vector also holds
  ``neighbour_slots`` nearest UAVs and, for a CUAV, the team block (M x 6), so its size changes
  with the team;
- ``set``: every other UAV the UAV knows of as one node (``(S, Dn)``, :data:`NODE_FEATURES`,
  nearest first, ``S`` = team size - 1 slots, the unused ones masked): the UAVs in view, and for
  a CUAV every alive MUAV on the team link too. The observation vector has no neighbour or team
  block, so it is the same for any team, and so is each node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from hgam_fly.compiling import inner_kernel
from hgam_fly.profile import Profile

NEIGHBOUR_FEATURES = ("dx", "dy", "dist", "vx", "vy", "battery", "is_muav", "is_cuav", "present")
POI_FEATURES = ("dx", "dy", "data", "present")
TEAM_FEATURES = ("battery", "charged", "dx", "dy", "dist", "alive")
GRAPH_SLOTS = ("closest_muav", "closest_cuav")
# a node of the set layout: offsets and distance over the workspace diagonal; ``near`` = 1 - dist /
# view range inside the view (0 beyond); velocity over step length (0 unless in view); battery and
# charged energy as fractions (``charged`` only over the CUAV's team link); role one-hot
NODE_FEATURES = ("dx", "dy", "dist", "near", "vx", "vy", "battery", "charged", "is_muav", "is_cuav",
                 "in_view", "present")
LAYOUTS = ("slots", "set")
# a UAV counts its team link silent once it has heard no mate for this many mission steps (the last
# report at step S - 1, silent from S + 2): the batched env's Observation.link and the flying
# agent's Perception.team_link alike
LINK_SILENT_STEPS = 3
N_NBR = len(NEIGHBOUR_FEATURES)
N_NODE = len(NODE_FEATURES)
N_POI = len(POI_FEATURES)
N_TEAM = len(TEAM_FEATURES)


@dataclass(frozen=True)
class ObsField:
    """One named block of an observation vector."""

    name: str
    size: int
    meaning: str


@dataclass(frozen=True)
class ObservationSpec:
    """The fixed layout of one role's observation vector."""

    role: str
    fields: tuple[ObsField, ...]

    @property
    def size(self) -> int:
        return sum(f.size for f in self.fields)

    def slice(self, name: str) -> slice:
        start = 0
        for f in self.fields:
            if f.name == name:
                return slice(start, start + f.size)
            start += f.size
        raise KeyError(f"observation of role {self.role!r} has no field {name!r}")

    def offset(self, name: str) -> int:
        return self.slice(name).start

    def to_dict(self) -> dict:
        out, start = [], 0
        for f in self.fields:
            out.append({"name": f.name, "start": start, "stop": start + f.size, "meaning": f.meaning})
            start += f.size
        return {"role": self.role, "size": self.size, "fields": out}


def graph_shape(profile: Profile) -> tuple[int, int]:
    """``(slots, features)`` of one UAV's local graph: ``(2, N_NBR)`` in the slots layout,
    ``(max(team size - 1, 1), N_NODE)`` in the set layout."""
    if profile.observation.layout == "set":
        return max(profile.team.size - 1, 1), N_NODE
    return len(GRAPH_SLOTS), N_NBR


def learner_sizes(profile: Profile) -> dict[str, int]:
    """What a learner's networks are built from: the ``muav``/``cuav`` observation sizes and the
    local graph's ``slots`` and ``node`` features (:func:`graph_shape`)."""
    slots, node = graph_shape(profile)
    specs = observation_specs(profile)
    return {"muav": specs["muav"].size, "cuav": specs["cuav"].size, "slots": slots, "node": node}


def observation_specs(profile: Profile) -> dict[str, ObservationSpec]:
    """The MUAV and CUAV observation layouts for a profile (its view and layout; in the slots
    layout the team size too)."""
    o = profile.observation
    in_set = o.layout == "set"
    n = profile.sensors.laser_beams
    g = o.coverage_grid
    nbr = (f"{o.neighbour_slots} nearest UAVs in view, nearest first, each {NEIGHBOUR_FEATURES}: "
           "offsets/dist over view range, velocity over step length, battery fraction, role one-hot, "
           "1 if the slot is used")
    cov = f"team coverage map, {g} x {g} cells, entry iy * {g} + ix: 1 = no MUAV has been in that cell yet"
    common = [
        ObsField("laser", n, f"{n} beams at world angles 2*pi*k/{n}, range over view range (1 = free)"),
        ObsField("position", 2, "x / W, y / H"),
        ObsField("velocity", 2, "vx, vy over step length"),
        ObsField("time", 1, "step / max_steps"),
    ]
    muav = [
        *common,
        ObsField("energy", 3, "remaining, charged, consumed over battery_max"),
        ObsField("role", 2, "one-hot (muav, cuav) = (1, 0)"),
        *(() if in_set else (ObsField("neighbours", o.neighbour_slots * N_NBR, nbr),)),
        ObsField("pois", o.poi_slots * N_POI,
                 f"{o.poi_slots} nearest PoIs with data in view, each {POI_FEATURES}: offsets over view "
                 "range, data over data max, 1 if used"),
        ObsField("sectors", o.sectors,
                 f"remaining data in view per {o.sectors} world-angle sectors, over the data expected in a sector"),
        ObsField("coverage", g * g, cov),
    ]
    cuav = [
        *common,
        ObsField("role", 2, "one-hot (muav, cuav) = (0, 1)"),
        *(() if in_set else (
            ObsField("neighbours", o.neighbour_slots * N_NBR, nbr),
            ObsField("team", profile.team.muavs * N_TEAM,
                     f"every MUAV in index order, each {TEAM_FEATURES}: energy over battery_max, offsets/dist "
                     "over workspace diagonal, 1 if alive"))),
        ObsField("coverage", g * g, cov),
    ]
    return {"muav": ObservationSpec("muav", tuple(muav)), "cuav": ObservationSpec("cuav", tuple(cuav))}


def scratch_size(profile: Profile) -> int:
    """Entries the encoders' scratch arrays need for this profile."""
    return max(profile.team.size, profile.observation.poi_slots + 1)


class ObsParams(NamedTuple):
    """Scalars the encoder needs, in a form numba can take."""

    view_range: float
    width: float
    height: float
    diag: float
    step_length: float
    battery_max: float
    max_steps: float
    data_max: float
    sector_norm: float
    n_nbr_slots: int
    n_poi_slots: int
    node_set: bool           # the set layout: nodes instead of slots, no team block
    n_sectors: int
    coverage_grid: int
    # offsets into the MUAV vector
    m_laser: int
    m_pos: int
    m_vel: int
    m_time: int
    m_energy: int
    m_role: int
    m_nbr: int
    m_poi: int
    m_sec: int
    m_cov: int
    # offsets into the CUAV vector
    c_laser: int
    c_pos: int
    c_vel: int
    c_time: int
    c_role: int
    c_nbr: int
    c_team: int
    c_cov: int


def obs_params(profile: Profile) -> ObsParams:
    specs = observation_specs(profile)
    m, c = specs["muav"], specs["cuav"]
    node_set = profile.observation.layout == "set"

    def at(spec: ObservationSpec, name: str) -> int:
        return -1 if node_set and name in ("neighbours", "team") else spec.offset(name)

    width, height, _ = profile.world.size
    view = profile.view_range
    sectors = profile.observation.sectors
    # Data expected in one sector of the view disk (or of the workspace, whichever is smaller)
    # when the PoIs are spread evenly and full: keeps sector values near 1 at the start.
    area = min(math.pi * view * view, width * height)
    sector_norm = max(profile.pois.count * area / (width * height) / max(sectors, 1), 1e-9) * profile.pois.data[1]
    return ObsParams(
        view_range=float(view), width=float(width), height=float(height),
        diag=float(math.hypot(width, height)), step_length=float(profile.uav.step_length),
        battery_max=float(profile.energy.battery_max), max_steps=float(profile.world.max_steps),
        data_max=float(profile.pois.data[1]), sector_norm=float(sector_norm),
        n_nbr_slots=0 if node_set else profile.observation.neighbour_slots,
        n_poi_slots=profile.observation.poi_slots, node_set=node_set,
        n_sectors=sectors, coverage_grid=profile.observation.coverage_grid,
        m_laser=m.offset("laser"), m_pos=m.offset("position"), m_vel=m.offset("velocity"),
        m_time=m.offset("time"), m_energy=m.offset("energy"), m_role=m.offset("role"),
        m_nbr=at(m, "neighbours"), m_poi=m.offset("pois"), m_sec=m.offset("sectors"), m_cov=m.offset("coverage"),
        c_laser=c.offset("laser"), c_pos=c.offset("position"), c_vel=c.offset("velocity"),
        c_time=c.offset("time"), c_role=c.offset("role"), c_nbr=at(c, "neighbours"),
        c_team=at(c, "team"), c_cov=c.offset("coverage"),
    )


@inner_kernel
def _write_common(out, view_range, width, height, step_length, max_steps, o_laser, o_pos, o_vel, o_time, laser,
                  pos, vel, t):
    for k in range(laser.shape[0]):
        out[o_laser + k] = laser[k] / view_range
    out[o_pos] = pos[0] / width
    out[o_pos + 1] = pos[1] / height
    out[o_vel] = vel[0] / step_length
    out[o_vel + 1] = vel[1] / step_length
    out[o_time] = t / max_steps


@inner_kernel
def _write_coverage(out, at, visited):
    g = visited.shape[0]
    for iy in range(g):
        for ix in range(g):
            out[at + iy * g + ix] = 0.0 if visited[ix, iy] else 1.0


def mark_cells(visited, pos, ok, width, height):
    """Mark the coverage cells (G, G) indexed [ix, iy] holding the positions ``pos`` (K, 2)
    where ``ok`` (K,). Plain Python (a flying agent's few rows: microseconds, nothing to compile);
    :func:`mark_visited` is the same function compiled, for the batched worlds."""
    g = visited.shape[0]
    for j in range(pos.shape[0]):
        if ok[j] and g > 0:
            ix = min(max(int(pos[j, 0] / width * g), 0), g - 1)
            iy = min(max(int(pos[j, 1] / height * g), 0), g - 1)
            visited[ix, iy] = True


mark_visited = njit(cache=True)(mark_cells)


@inner_kernel
def _write_neighbour(out, at, view_range, step_length, pos, o_pos, o_vel, o_batt, o_role):
    dx = o_pos[0] - pos[0]
    dy = o_pos[1] - pos[1]
    out[at] = dx / view_range
    out[at + 1] = dy / view_range
    out[at + 2] = math.sqrt(dx * dx + dy * dy) / view_range
    out[at + 3] = o_vel[0] / step_length
    out[at + 4] = o_vel[1] / step_length
    out[at + 5] = o_batt
    out[at + 6] = 1.0 if o_role == 0 else 0.0
    out[at + 7] = 1.0 if o_role == 1 else 0.0
    out[at + 8] = 1.0


@inner_kernel
def _sort_known(pos, others_pos, others_role, others_ok, view_range, link, dist, order):
    """Distances ``dist`` (K,) of the other UAVs known (in view; with ``link``, MUAVs beyond it
    too), inf for the rest, and ``order`` (K,) their indices nearest first."""
    k = others_pos.shape[0]
    for j in range(k):
        dx = others_pos[j, 0] - pos[0]
        dy = others_pos[j, 1] - pos[1]
        d = math.sqrt(dx * dx + dy * dy)
        known = others_ok[j] and (d <= view_range or (link and others_role[j] == 0))
        dist[j] = d if known else math.inf
        # insertion sort by distance: k is a handful of UAVs, ties keep index order
        i = j
        while i > 0 and dist[order[i - 1]] > dist[j]:
            order[i] = order[i - 1]
            i -= 1
        order[i] = j


@inner_kernel
def _node_set(graph, graph_mask, p, pos, others_pos, others_vel, others_batt, others_chg, others_role,
              others_ok, link, dist, order):
    """The set layout's nodes (S, N_NODE), nearest first, and their mask (S,): the UAVs in view
    and, with ``link`` (a CUAV), every alive MUAV on the team link; ``dist``/``order`` scratch."""
    _sort_known(pos, others_pos, others_role, others_ok, p.view_range, link, dist, order)
    graph[:, :] = 0.0
    graph_mask[:] = False
    k = others_pos.shape[0]
    for s in range(min(k, graph.shape[0])):
        j = order[s]
        d = dist[j]
        if d == math.inf:
            break
        node = graph[s]
        in_view = d <= p.view_range
        node[0] = (others_pos[j, 0] - pos[0]) / p.diag
        node[1] = (others_pos[j, 1] - pos[1]) / p.diag
        node[2] = d / p.diag
        node[3] = 1.0 - d / p.view_range if in_view else 0.0
        if in_view:
            node[4] = others_vel[j, 0] / p.step_length
            node[5] = others_vel[j, 1] / p.step_length
        node[6] = others_batt[j]
        node[7] = others_chg[j] if link else 0.0
        node[8] = 1.0 if others_role[j] == 0 else 0.0
        node[9] = 1.0 if others_role[j] == 1 else 0.0
        node[10] = 1.0 if in_view else 0.0
        node[11] = 1.0
        graph_mask[s] = True


@inner_kernel
def _neighbours(out, at, graph, graph_mask, p, pos, others_pos, others_vel, others_batt, others_role, others_ok,
                dist, order):
    """Neighbour slots (nearest first) and the two graph slots; ``dist``/``order`` (K,) scratch."""
    k = others_pos.shape[0]
    # link is False here (the slots layout), passed as a runtime bool: numba compiles a separate
    # specialization for every literal argument (True, False, 0), seconds of a first run each
    _sort_known(pos, others_pos, others_role, others_ok, p.view_range, p.node_set, dist, order)
    for s in range(p.n_nbr_slots):
        base = at + s * N_NBR
        for f in range(N_NBR):
            out[base + f] = 0.0
        if s < k and dist[order[s]] < math.inf:
            j = order[s]
            _write_neighbour(out, base, p.view_range, p.step_length, pos, others_pos[j], others_vel[j],
                             others_batt[j], others_role[j])
    graph[:, :] = 0.0
    graph_mask[:] = False
    for s in range(k):
        j = order[s]
        if dist[j] == math.inf:
            break
        slot = others_role[j]
        if not graph_mask[slot]:
            graph_mask[slot] = True
            _write_neighbour(graph[slot], np.int64(0), p.view_range, p.step_length, pos, others_pos[j],
                             others_vel[j], others_batt[j], others_role[j])


def _muav_encoder(layout: int):
    """:func:`encode_muav` for ``layout``: :data:`ANY_LAYOUT` chooses by ``p.node_set`` at run
    time (the batched env); :data:`SLOTS` or :data:`SET` compiles only that layout's neighbour
    code, since numba drops a branch on a constant (a flying agent needs one layout: a first run
    compiles a second less)."""

    @njit(cache=True)
    def encode_muav(out, graph, graph_mask, p, laser, pos, vel, t, energy,
                    others_pos, others_vel, others_batt, others_chg, others_role, others_ok,
                    poi_pos, poi_data, poi_ok, visited, scratch_f, scratch_i):
        """Write one MUAV's observation into ``out`` (Dm,) and its local graph into ``graph``
        (2, Dn) / ``graph_mask`` (2,) (the slots layout) or its node set (S, N_NODE) / (S,) (the set
        layout; ``others_chg`` (K,) is read only over a CUAV's link). Returns the index of the nearest
        PoI with data in view, or -1.

        ``scratch_f`` / ``scratch_i``: float and int work arrays of at least
        ``max(K, poi_slots + 1)`` entries (:func:`scratch_size`), so the hot path allocates nothing.
        """
        _write_common(out, p.view_range, p.width, p.height, p.step_length, p.max_steps, p.m_laser, p.m_pos,
                      p.m_vel, p.m_time, laser, pos, vel, t)
        out[p.m_energy] = energy[0] / p.battery_max
        out[p.m_energy + 1] = energy[1] / p.battery_max
        out[p.m_energy + 2] = energy[2] / p.battery_max
        out[p.m_role] = 1.0
        out[p.m_role + 1] = 0.0
        if layout == SET or (layout == ANY_LAYOUT and p.node_set):
            _node_set(graph, graph_mask, p, pos, others_pos, others_vel, others_batt, others_chg, others_role,
                      others_ok, not p.node_set, scratch_f, scratch_i)      # link False, as a runtime bool
        else:
            _neighbours(out, p.m_nbr, graph, graph_mask, p, pos, others_pos, others_vel, others_batt,
                        others_role, others_ok, scratch_f, scratch_i)
        return _muav_pois(out, p, pos, poi_pos, poi_data, poi_ok, visited, scratch_f, scratch_i)

    return encode_muav


@inner_kernel
def _muav_pois(out, p, pos, poi_pos, poi_data, poi_ok, visited, scratch_f, scratch_i):
    """The PoI slots, sectors and coverage of a MUAV's observation; returns the nearest PoI's index."""

    n = poi_pos.shape[0]
    k = p.n_poi_slots
    best_d = scratch_f
    best_i = scratch_i
    for s in range(k + 1):
        best_d[s] = math.inf
        best_i[s] = -1
    for s in range(p.n_sectors):
        out[p.m_sec + s] = 0.0
    _write_coverage(out, p.m_cov, visited)
    sector_width = 2.0 * math.pi / max(p.n_sectors, 1)
    view2 = p.view_range * p.view_range
    for i in range(n):
        if not poi_ok[i] or poi_data[i] <= 0.0:
            continue
        dx = poi_pos[i, 0] - pos[0]
        dy = poi_pos[i, 1] - pos[1]
        d2 = dx * dx + dy * dy
        if d2 > view2:
            continue
        d = math.sqrt(d2)
        if p.n_sectors > 0:
            a = math.atan2(dy, dx)
            if a < 0.0:
                a += 2.0 * math.pi
            s = min(int(a / sector_width), p.n_sectors - 1)
            out[p.m_sec + s] += poi_data[i] / p.sector_norm
        # insertion into the sorted short list of the k nearest (plus one for the nearest when k=0)
        j = k
        if d < best_d[j]:
            while j > 0 and d < best_d[j - 1]:
                best_d[j] = best_d[j - 1]
                best_i[j] = best_i[j - 1]
                j -= 1
            best_d[j] = d
            best_i[j] = i
    for s in range(k):
        base = p.m_poi + s * N_POI
        i = best_i[s]
        if i >= 0:
            out[base] = (poi_pos[i, 0] - pos[0]) / p.view_range
            out[base + 1] = (poi_pos[i, 1] - pos[1]) / p.view_range
            out[base + 2] = poi_data[i] / p.data_max
            out[base + 3] = 1.0
        else:
            out[base] = 0.0
            out[base + 1] = 0.0
            out[base + 2] = 0.0
            out[base + 3] = 0.0
    return best_i[0]


def _cuav_encoder(layout: int):
    """:func:`encode_cuav` for ``layout`` (as :func:`_muav_encoder`)."""

    @njit(cache=True)
    def encode_cuav(out, graph, graph_mask, p, laser, pos, vel, t,
                    others_pos, others_vel, others_batt, others_chg, others_role, others_ok,
                    team_pos, team_energy, team_ok, visited, scratch_f, scratch_i):
        """Write one CUAV's observation into ``out`` (Dc,) and its local graph.

        ``team_pos`` (M, 2), ``team_energy`` (M, 2) remaining and charged energy, ``team_ok`` (M,):
        the team block of the slots layout. In the set layout the team link's MUAVs are nodes, from
        ``others_*`` (``others_chg`` (K,): charged energy over battery_max).
        """
        _write_common(out, p.view_range, p.width, p.height, p.step_length, p.max_steps, p.c_laser, p.c_pos,
                      p.c_vel, p.c_time, laser, pos, vel, t)
        out[p.c_role] = 0.0
        out[p.c_role + 1] = 1.0
        _write_coverage(out, p.c_cov, visited)
        if layout == SET or (layout == ANY_LAYOUT and p.node_set):
            _node_set(graph, graph_mask, p, pos, others_pos, others_vel, others_batt, others_chg, others_role,
                      others_ok, p.node_set, scratch_f, scratch_i)          # link True, as a runtime bool
        else:
            _neighbours(out, p.c_nbr, graph, graph_mask, p, pos, others_pos, others_vel, others_batt,
                        others_role, others_ok, scratch_f, scratch_i)
            _team_block(out, p.c_team, p.battery_max, p.diag, pos, team_pos, team_energy, team_ok)

    return encode_cuav


@inner_kernel
def _team_block(out, at, battery_max, diag, pos, team_pos, team_energy, team_ok):
    """The slots layout's team block of a CUAV (at ``out[at]``): every MUAV's energy and offset."""
    for m in range(team_pos.shape[0]):
        base = at + m * N_TEAM
        if team_ok[m]:
            dx = team_pos[m, 0] - pos[0]
            dy = team_pos[m, 1] - pos[1]
            out[base] = team_energy[m, 0] / battery_max
            out[base + 1] = team_energy[m, 1] / battery_max
            out[base + 2] = dx / diag
            out[base + 3] = dy / diag
            out[base + 4] = math.sqrt(dx * dx + dy * dy) / diag
            out[base + 5] = 1.0
        else:
            for f in range(N_TEAM):
                out[base + f] = 0.0


# The layouts an encoder is compiled for (see _muav_encoder).
ANY_LAYOUT, SLOTS, SET = 0, 1, 2
LAYOUTS = {"slots": SLOTS, "set": SET}
encode_muav = _muav_encoder(ANY_LAYOUT)
encode_cuav = _cuav_encoder(ANY_LAYOUT)
MUAV_ENCODERS = {name: _muav_encoder(code) for name, code in LAYOUTS.items()}
CUAV_ENCODERS = {name: _cuav_encoder(code) for name, code in LAYOUTS.items()}
