"""The batched world: its arrays, its parameters, and one step of B worlds at once.

:class:`WorldState` holds every world's arrays with the batch axis first (axis names in
:mod:`hgam_fly.world`). Motion is not done here: a motion model (:mod:`hgam_fly.dynamics`) moves
the UAVs first, then :func:`step_worlds` applies the rules to the new positions:

    collisions -> collection -> energy and charging -> lasers and observations -> dilemma
    -> rewards (every term kept apart in ``terms``)

Reward terms (``TERMS``; the reward is their sum, penalties stored negative):

=========  =====================================================================  ===========
term       meaning                                                                 paper group
=========  =====================================================================  ===========
collect    MUAV: ``w_c * c``, data collected                                       h
move       MUAV: ``w_l * l / step_length``, the small movement reward              iota
approach   MUAV: ``w_approach`` x progress towards the PoI it was nearest to       iota
idle       MUAV: ``-p_idle`` when it collected nothing                             pl
dilemma    MUAV: ``-p_dilemma`` when a rotation loop is detected                   pl
charge     CUAV: ``w_e * f_t`` when it stored energy in a battery                  h
distance   CUAV: ``-w_d * dist(lowest-battery MUAV) / diagonal``                   iota
urgency    CUAV: ``-w_u * (1 - battery fraction of that MUAV)``                    iota
hierarchy  CUAV: ``-plow_t`` x (1, 6/5, 1/3, 1/4) by appendix C's cases            pl
collision  both: ``-collision`` when it hits an obstacle or a wall                 pb
laser      both: ``-laser_warning`` when its shortest laser is below the threshold pb
=========  =====================================================================  ===========

``iota`` for the CUAV is written in the paper as ``w_d * l + w_e * Er`` and called a penalty, yet
added in ``r = h + iota - pl - pb``. We keep it a penalty (negative), measure urgency as the
battery *deficit* so that it grows as the MUAV empties, and give it its own weight ``w_u``:
the paper's ``w_e`` is already the charging reward weight (1.6). ``plow_t`` is ``plow``, raised
by ``critical_factor`` while some MUAV is below ``critical_battery`` of a full battery.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from hgam_fly.compiling import interpreted
from hgam_fly.profile import Profile
from hgam_fly.world.geometry import beam_directions, cast_lasers, clearance
from hgam_fly.world.observation import (
    ObsParams,
    encode_cuav,
    encode_muav,
    graph_shape,
    mark_visited,
    obs_params,
    observation_specs,
    scratch_size,
)
from hgam_fly.world.rules import apply_energy, charge_targets, collect, dilemma, jain

TERMS = (
    "collect", "move", "approach", "idle", "dilemma",
    "charge", "distance", "urgency", "hierarchy",
    "collision", "laser",
)
PAPER_GROUPS = {
    "h": ("collect", "charge"),
    "iota": ("move", "approach", "distance", "urgency"),
    "pl": ("idle", "dilemma", "hierarchy"),
    "pb": ("collision", "laser"),
}
(T_COLLECT, T_MOVE, T_APPROACH, T_IDLE, T_DILEMMA, T_CHARGE, T_DISTANCE, T_URGENCY,
 T_HIERARCHY, T_COLLISION, T_LASER) = range(len(TERMS))


class RuleParams(NamedTuple):
    n_muav: int
    n_cuav: int
    width: float
    height: float
    diag: float
    uav_radius: float
    step_length: float
    sensing_radius: float
    charging_radius: float
    collect_rate: float
    e0: float
    battery_max: float
    beta: float
    kappa: float
    max_steps: int
    laser_range: float
    laser_warning: float
    w_c: float
    w_l: float
    w_approach: float
    p_idle: float
    p_dilemma: float
    w_e: float
    w_f: float
    w_d: float
    w_u: float
    plow: float
    critical_battery: float
    critical_factor: float
    p_collision: float
    p_laser: float


def rule_params(profile: Profile) -> RuleParams:
    w, h, _ = profile.world.size
    r = profile.rewards
    return RuleParams(
        n_muav=profile.team.muavs, n_cuav=profile.team.cuavs, width=float(w), height=float(h),
        diag=float(math.hypot(w, h)), uav_radius=profile.uav.radius,
        step_length=profile.uav.step_length, sensing_radius=profile.muav.sensing_radius,
        charging_radius=profile.cuav.charging_radius, collect_rate=profile.pois.collect_rate,
        e0=profile.cuav.charge_per_step, battery_max=profile.energy.battery_max,
        beta=profile.energy.beta, kappa=profile.energy.kappa, max_steps=profile.world.max_steps,
        laser_range=float(profile.view_range), laser_warning=profile.sensors.laser_warning,
        w_c=r.muav.w_c, w_l=r.muav.w_l, w_approach=r.muav.w_approach, p_idle=r.muav.p_idle,
        p_dilemma=r.muav.p_dilemma, w_e=r.cuav.w_e, w_f=r.cuav.w_f, w_d=r.cuav.w_d,
        w_u=r.cuav.w_u, plow=r.cuav.plow, critical_battery=r.cuav.critical_battery,
        critical_factor=r.cuav.critical_factor, p_collision=r.collision, p_laser=r.laser_warning,
    )


class WorldState(NamedTuple):
    """Every world's arrays, batch axis first. Energy arrays cover MUAVs only (M)."""

    pos: np.ndarray          # (B, U, 2) float64, units
    vel: np.ndarray          # (B, U, 2) float64, units per step
    alive: np.ndarray        # (B, U) bool; False once lost (event)
    poi_pos: np.ndarray      # (B, P, 2)
    poi_data0: np.ndarray    # (B, P) initial data
    poi_data: np.ndarray     # (B, P) remaining data
    poi_on: np.ndarray       # (B, P) bool, appeared
    poi_appear: np.ndarray   # (B, P) int64, step at which it appears
    cyl: np.ndarray          # (B, Kc, 3) cx, cy, r
    cyl_on: np.ndarray       # (B, Kc) bool
    box: np.ndarray          # (B, Kb, 4) cx, cy, hx, hy
    box_on: np.ndarray       # (B, Kb) bool
    e_rem: np.ndarray        # (B, M) remaining energy
    e_chg: np.ndarray        # (B, M) energy charged in (stored)
    e_con: np.ndarray        # (B, M) energy consumed
    e_init: np.ndarray       # (B, M) energy at the start
    c_stored: np.ndarray     # (B, C) energy each CUAV stored in batteries
    c_wasted: np.ndarray     # (B, C) energy each CUAV wasted on full batteries
    c_active: np.ndarray     # (B, C) int64, steps spent actively charging
    collected: np.ndarray    # (B, M) data collected so far
    t: np.ndarray            # (B,) int64, steps taken this episode
    hist: np.ndarray         # (B, M, W, 2) ring of recent MUAV positions (dilemma)
    n_hist: np.ndarray       # (B,) int64, positions pushed into hist
    target_poi: np.ndarray   # (B, M) int64, nearest PoI with data in view at the last observation
    lasers: np.ndarray       # (B, U, N) laser ranges at the last observation
    visited: np.ndarray      # (B, G, G) bool, coverage cells [ix, iy] some MUAV has been in
    # a team-link dropout (event): until step link_until every UAV knows its mates as they were
    link_until: np.ndarray   # (B,) int64, 0: the link is up
    stale_pos: np.ndarray    # (B, U, 2) positions when the link dropped
    stale_vel: np.ndarray    # (B, U, 2)
    stale_rem: np.ndarray    # (B, M) remaining energy
    stale_chg: np.ndarray    # (B, M) charged energy


class StepOut(NamedTuple):
    """What one step produces, batch axis first."""

    obs_muav: np.ndarray     # (B, M, Dm) float32
    obs_cuav: np.ndarray     # (B, C, Dc) float32
    graph: np.ndarray        # (B, U, S, Dn) float32: each UAV's local graph (observation.graph_shape)
    graph_mask: np.ndarray   # (B, U, S) bool
    reward: np.ndarray       # (B, U) float64
    terms: np.ndarray        # (B, U, len(TERMS)) float64
    collected: np.ndarray    # (B, M) data collected this step
    stored: np.ndarray       # (B, C) energy stored this step
    wasted: np.ndarray       # (B, C) energy wasted this step
    target: np.ndarray       # (B, C) int64, MUAV charged this step or -1
    collided: np.ndarray     # (B, U) bool
    depleted: np.ndarray     # (B, M) bool
    dilemma: np.ndarray      # (B, M) bool


def allocate_state(profile: Profile, num_envs: int) -> WorldState:
    b, u, m, c = num_envs, profile.team.size, profile.team.muavs, profile.team.cuavs
    p = profile.pois.count + profile.extra_pois
    kc = profile.obstacles.cylinders.count + profile.extra_cylinders
    kb = profile.obstacles.boxes.count + profile.extra_boxes
    w = profile.dilemma.window
    n = profile.sensors.laser_beams
    f, i = np.float64, np.int64
    return WorldState(
        pos=np.zeros((b, u, 2), f), vel=np.zeros((b, u, 2), f), alive=np.ones((b, u), bool),
        poi_pos=np.zeros((b, p, 2), f), poi_data0=np.zeros((b, p), f), poi_data=np.zeros((b, p), f),
        poi_on=np.zeros((b, p), bool), poi_appear=np.zeros((b, p), i),
        cyl=np.zeros((b, kc, 3), f), cyl_on=np.zeros((b, kc), bool),
        box=np.zeros((b, kb, 4), f), box_on=np.zeros((b, kb), bool),
        e_rem=np.zeros((b, m), f), e_chg=np.zeros((b, m), f), e_con=np.zeros((b, m), f),
        e_init=np.zeros((b, m), f), c_stored=np.zeros((b, c), f), c_wasted=np.zeros((b, c), f),
        c_active=np.zeros((b, c), i), collected=np.zeros((b, m), f), t=np.zeros(b, i),
        hist=np.zeros((b, m, w, 2), f), n_hist=np.zeros(b, i), target_poi=np.full((b, m), -1, i),
        lasers=np.zeros((b, u, n), f),
        visited=np.zeros((b, profile.observation.coverage_grid, profile.observation.coverage_grid), bool),
        link_until=np.zeros(b, i), stale_pos=np.zeros((b, u, 2), f), stale_vel=np.zeros((b, u, 2), f),
        stale_rem=np.zeros((b, m), f), stale_chg=np.zeros((b, m), f),
    )


class Scratch(NamedTuple):
    """Work arrays of the step kernels, one row per world, so the hot path allocates nothing."""

    role: np.ndarray         # (U,) int64, 0 MUAV, 1 CUAV (constant)
    batt: np.ndarray         # (B, U) battery fraction as others see it (1 for CUAVs)
    chg: np.ndarray          # (B, U) charged energy over battery_max, as the team link carries it (0 for CUAVs)
    ok: np.ndarray           # (B, U) bool
    team_energy: np.ndarray  # (B, M, 2)
    energy: np.ndarray       # (B, 3)
    enc_f: np.ndarray        # (B, S) encoder scratch
    enc_i: np.ndarray        # (B, S) int64 encoder scratch
    mf: np.ndarray           # (B, 6, M) demand, after_use, frac_chg, frac_rem, incoming, stored
    mb: np.ndarray           # (B, M) bool


def allocate_scratch(profile: Profile, num_envs: int) -> Scratch:
    b, u, m = num_envs, profile.team.size, profile.team.muavs
    size = scratch_size(profile)
    role = np.zeros(u, np.int64)
    role[m:] = 1
    return Scratch(
        role=role, batt=np.ones((b, u)), chg=np.zeros((b, u)), ok=np.zeros((b, u), bool),
        team_energy=np.zeros((b, m, 2)),
        energy=np.zeros((b, 3)), enc_f=np.zeros((b, size)), enc_i=np.zeros((b, size), np.int64),
        mf=np.zeros((b, 6, m)), mb=np.zeros((b, m), bool),
    )


def allocate_out(profile: Profile, num_envs: int) -> StepOut:
    specs = observation_specs(profile)
    b, u, m, c = num_envs, profile.team.size, profile.team.muavs, profile.team.cuavs
    slots, feats = graph_shape(profile)
    return StepOut(
        obs_muav=np.zeros((b, m, specs["muav"].size), np.float32),
        obs_cuav=np.zeros((b, c, specs["cuav"].size), np.float32),
        graph=np.zeros((b, u, slots, feats), np.float32), graph_mask=np.zeros((b, u, slots), bool),
        reward=np.zeros((b, u)), terms=np.zeros((b, u, len(TERMS))),
        collected=np.zeros((b, m)), stored=np.zeros((b, c)), wasted=np.zeros((b, c)),
        target=np.full((b, c), -1, np.int64), collided=np.zeros((b, u), bool),
        depleted=np.zeros((b, m), bool), dilemma=np.zeros((b, m), bool),
    )


class World:
    """The constants of a batched world: parameters, beam directions, observation layout."""

    def __init__(self, profile: Profile):
        self.profile = profile
        self.rules = rule_params(profile)
        self.obs = obs_params(profile)
        self.specs = observation_specs(profile)
        self.dirs = beam_directions(profile.sensors.laser_beams)


@njit(cache=True)
def _observe_env(s, b, p, op, dirs, out, w):
    m = p.n_muav
    u = s.pos.shape[1]
    # the mates as the team link carries them: now, or as they were when it dropped
    stale = s.t[b] < s.link_until[b]
    mates_pos = s.stale_pos[b] if stale else s.pos[b]
    mates_vel = s.stale_vel[b] if stale else s.vel[b]
    rem = s.stale_rem[b] if stale else s.e_rem[b]
    chg_e = s.stale_chg[b] if stale else s.e_chg[b]
    batt = w.batt[b]
    chg = w.chg[b]
    for j in range(m):
        batt[j] = rem[j] / p.battery_max
        chg[j] = chg_e[j] / p.battery_max
    others_ok = w.ok[b]
    team_energy = w.team_energy[b]
    for j in range(m):
        team_energy[j, 0] = rem[j]
        team_energy[j, 1] = chg_e[j]
    energy = w.energy[b]
    for j in range(u):
        if not s.alive[b, j]:
            # A lost UAV observes nothing; its rows stay as they were and are masked by `alive`.
            continue
        cast_lasers(s.pos[b, j, 0], s.pos[b, j, 1], dirs, s.cyl[b], s.cyl_on[b], s.box[b],
                    s.box_on[b], p.width, p.height, p.laser_range, s.lasers[b, j])
        for k in range(u):
            others_ok[k] = s.alive[b, k] and k != j
        t = float(s.t[b])
        if j < m:
            energy[0] = s.e_rem[b, j]
            energy[1] = s.e_chg[b, j]
            energy[2] = s.e_con[b, j]
            s.target_poi[b, j] = encode_muav(
                out.obs_muav[b, j], out.graph[b, j], out.graph_mask[b, j], op, s.lasers[b, j],
                s.pos[b, j], s.vel[b, j], t, energy, mates_pos, mates_vel, batt, chg, w.role, others_ok,
                s.poi_pos[b], s.poi_data[b], s.poi_on[b], s.visited[b], w.enc_f[b], w.enc_i[b])
        else:
            encode_cuav(
                out.obs_cuav[b, j - m], out.graph[b, j], out.graph_mask[b, j], op, s.lasers[b, j],
                s.pos[b, j], s.vel[b, j], t, mates_pos, mates_vel, batt, chg, w.role, others_ok,
                mates_pos[:m], team_energy, s.alive[b, :m], s.visited[b], w.enc_f[b], w.enc_i[b])


@njit(cache=True, parallel=True)
def observe_worlds(s, p, op, dirs, envs, out, w):
    """Lasers and observations of the worlds listed in ``envs`` (int64 indices)."""
    for i in prange(envs.shape[0]):
        _observe_env(s, envs[i], p, op, dirs, out, w)


@njit(cache=True)
def _rules_env(s, b, prev_pos, moved, p, out, w):
    """Sections 1-6 of a step of world ``b``, before its lasers and observations; returns the mean
    battery after use (section 7's hierarchy compares against it)."""
    m = p.n_muav
    c = p.n_cuav
    u = m + c
    terms = out.terms[b]
    terms[:, :] = 0.0

    # 1. collisions at the new positions
    for j in range(u):
        out.collided[b, j] = False
        if s.alive[b, j]:
            gap = clearance(s.pos[b, j, 0], s.pos[b, j, 1], s.cyl[b], s.cyl_on[b], s.box[b],
                            s.box_on[b], p.width, p.height)
            out.collided[b, j] = gap <= p.uav_radius

    # 2. collection
    muav_ok = s.alive[b, :m]
    collect(s.pos[b, :m], muav_ok, s.poi_pos[b], s.poi_data[b], s.poi_on[b],
            p.sensing_radius, p.collect_rate, out.collected[b], w.mb[b])

    # 3. energy and charging
    demand = w.mf[b, 0]
    for j in range(m):
        demand[j] = (p.beta * out.collected[b, j] + p.kappa * moved[b, j]) if muav_ok[j] else 0.0
        s.collected[b, j] += out.collected[b, j]
    charge_targets(s.pos[b, m:], s.alive[b, m:], s.pos[b, :m], muav_ok, p.charging_radius,
                   out.target[b])
    # battery levels after use, before charge: appendix C compares the charged MUAV to the mean
    after_use = w.mf[b, 1]
    mean_after = 0.0
    n_ok = 0
    for j in range(m):
        after_use[j] = max(s.e_rem[b, j] - demand[j], 0.0)
        if muav_ok[j]:
            mean_after += after_use[j]
            n_ok += 1
    mean_after = mean_after / max(n_ok, 1)
    apply_energy(demand, out.target[b], p.e0, p.battery_max, s.e_rem[b], s.e_chg[b], s.e_con[b],
                 out.stored[b], out.wasted[b], out.depleted[b], w.mf[b, 4], w.mf[b, 5])
    for j in range(m):
        out.depleted[b, j] = out.depleted[b, j] and muav_ok[j]
    for k in range(c):
        s.c_stored[b, k] += out.stored[b, k]
        s.c_wasted[b, k] += out.wasted[b, k]
        if out.stored[b, k] > 0.0:
            s.c_active[b, k] += 1

    # 4. dilemma, against positions before this step, then push the new ones
    if s.n_hist[b] == 0:
        # the start position opens the history, so a loop back to it counts like any other
        for j in range(m):
            s.hist[b, j, 0, 0] = prev_pos[b, j, 0]
            s.hist[b, j, 0, 1] = prev_pos[b, j, 1]
        s.n_hist[b] = 1
    for j in range(m):
        out.dilemma[b, j] = muav_ok[j] and dilemma(s.pos[b, j], s.hist[b, j], s.n_hist[b])
    slot = s.n_hist[b] % s.hist.shape[2]
    for j in range(m):
        s.hist[b, j, slot, 0] = s.pos[b, j, 0]
        s.hist[b, j, slot, 1] = s.pos[b, j, 1]
    s.n_hist[b] += 1

    # 5. approach progress towards the PoI nearest at the previous observation
    for j in range(m):
        i = s.target_poi[b, j]
        if muav_ok[j] and i >= 0:
            d0 = math.hypot(prev_pos[b, j, 0] - s.poi_pos[b, i, 0], prev_pos[b, j, 1] - s.poi_pos[b, i, 1])
            d1 = math.hypot(s.pos[b, j, 0] - s.poi_pos[b, i, 0], s.pos[b, j, 1] - s.poi_pos[b, i, 1])
            progress = min(max((d0 - d1) / p.step_length, -1.0), 1.0)
            terms[j, T_APPROACH] = p.w_approach * progress

    # 6. coverage and time at the new state (then its lasers and observations: the callers)
    mark_visited(s.visited[b], s.pos[b, :m], muav_ok, p.width, p.height)
    s.t[b] += 1
    return mean_after


@njit(cache=True)
def _rewards_env(s, b, moved, p, out, w, mean_after):
    """Section 7 of a step of world ``b``: the reward terms, from the new state and its lasers."""
    m = p.n_muav
    c = p.n_cuav
    u = m + c
    terms = out.terms[b]
    muav_ok = s.alive[b, :m]
    after_use = w.mf[b, 1]

    # 7. rewards
    for j in range(u):
        if not s.alive[b, j]:
            continue
        if out.collided[b, j]:
            terms[j, T_COLLISION] = -p.p_collision
        shortest = math.inf
        for k in range(s.lasers.shape[2]):
            shortest = min(shortest, s.lasers[b, j, k])
        if shortest < p.laser_warning:
            terms[j, T_LASER] = -p.p_laser
    for j in range(m):
        if not muav_ok[j]:
            continue
        terms[j, T_COLLECT] = p.w_c * out.collected[b, j]
        terms[j, T_MOVE] = p.w_l * moved[b, j] / p.step_length
        if out.collected[b, j] <= 0.0:
            terms[j, T_IDLE] = -p.p_idle
        if out.dilemma[b, j]:
            terms[j, T_DILEMMA] = -p.p_dilemma
    if c > 0:
        frac_chg = w.mf[b, 2]
        frac_rem = w.mf[b, 3]
        lowest = -1
        for j in range(m):
            frac_chg[j] = min(s.e_chg[b, j] / p.battery_max, 1.0)
            frac_rem[j] = s.e_rem[b, j] / p.battery_max
            if muav_ok[j] and (lowest < 0 or s.e_rem[b, j] < s.e_rem[b, lowest]):
                lowest = j
        fairness = p.w_f * jain(frac_chg, muav_ok) + (1.0 - p.w_f) * jain(frac_rem, muav_ok)
        plow = p.plow
        if lowest >= 0 and frac_rem[lowest] < p.critical_battery:
            plow *= p.critical_factor
        for k in range(c):
            j = m + k
            if not s.alive[b, j]:
                continue
            if out.stored[b, k] > 0.0:
                terms[j, T_CHARGE] = p.w_e * fairness
            if lowest >= 0:
                dist = math.hypot(s.pos[b, j, 0] - s.pos[b, lowest, 0], s.pos[b, j, 1] - s.pos[b, lowest, 1])
                terms[j, T_DISTANCE] = -p.w_d * dist / p.diag
                terms[j, T_URGENCY] = -p.w_u * (1.0 - frac_rem[lowest])
            tgt = out.target[b, k]
            if tgt < 0:
                terms[j, T_HIERARCHY] = -plow
            elif out.stored[b, k] <= 0.0:
                terms[j, T_HIERARCHY] = -1.2 * plow
            elif after_use[tgt] > mean_after:
                terms[j, T_HIERARCHY] = -plow / 3.0
            else:
                terms[j, T_HIERARCHY] = -plow / 4.0
    for j in range(u):
        total = 0.0
        for k in range(terms.shape[1]):
            total += terms[j, k]
        out.reward[b, j] = total


@njit(cache=True)
def _step_env(s, b, prev_pos, moved, p, op, dirs, out, w):
    mean_after = _rules_env(s, b, prev_pos, moved, p, out, w)
    _observe_env(s, b, p, op, dirs, out, w)
    _rewards_env(s, b, moved, p, out, w, mean_after)


@njit(cache=True, parallel=True)
def step_worlds(s, prev_pos, moved, p, op, dirs, envs, out, w):
    """Apply one step of the rules to the worlds listed in ``envs``, after the motion model.

    prev_pos (B, U, 2) positions before the motion, moved (B, U) distance flown this step.
    """
    for i in prange(envs.shape[0]):
        _step_env(s, envs[i], prev_pos, moved, p, op, dirs, out, w)


step_world_rules = _rules_env
"""The rules of one world ``b``: :func:`step_worlds_rules` for a single world, called from Python
(the mission world beside the simulator's vehicles), which then never compiles the loop over worlds."""


@cache
def light_rules() -> Callable:
    """:data:`step_world_rules` for one world stepped from outside (the mission world): its Python
    source, with the collision check, the charging targets, the energy and the coverage marks
    interpreted too. The same state bit for bit (only the approach term, which this world never
    rewards, may differ by an ulp: Python's math.hypot); about 50 µs more a step for a 2m1c team
    (some 35 ms over a mission) against a second and a half less to compile on a first run.
    Collection (every MUAV against every PoI) and the dilemma (against the position history) stay
    compiled: interpreted they would cost a tenth of a millisecond a step more."""
    return interpreted(_rules_env, keep=("collect", "dilemma"))


@njit(cache=True)
def step_worlds_rules(s, prev_pos, moved, p, envs, out, w):
    """The rules of :func:`step_worlds` alone, one world after another: collisions, collection,
    energy and charging, dilemmas, coverage and time; no lasers, observations or rewards. For a
    world whose UAVs sense and decide for themselves (the mission world beside the simulator's
    vehicles): its state, endings and metrics are those of :func:`step_worlds`."""
    for i in range(envs.shape[0]):
        _rules_env(s, envs[i], prev_pos, moved, p, out, w)


__all__ = [
    "PAPER_GROUPS",
    "TERMS",
    "ObsParams",
    "RuleParams",
    "Scratch",
    "StepOut",
    "World",
    "WorldState",
    "allocate_out",
    "allocate_scratch",
    "allocate_state",
    "light_rules",
    "observe_worlds",
    "rule_params",
    "step_world_rules",
    "step_worlds",
    "step_worlds_rules",
]
