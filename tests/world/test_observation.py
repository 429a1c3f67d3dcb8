"""Observation layout and encoders (hgam_fly/world/observation.py), on hand-built perceptions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import load_profile
from hgam_fly.world.observation import (
    GRAPH_SLOTS,
    N_NBR,
    NEIGHBOUR_FEATURES,
    POI_FEATURES,
    TEAM_FEATURES,
    encode_cuav,
    encode_muav,
    obs_params,
    observation_specs,
    scratch_size,
)

# --- layout --------------------------------------------------------------------------------------


def test_observation_sizes_of_the_paper_profile_follow_from_its_fields(profile):
    o, n_beams = profile.observation, profile.sensors.laser_beams
    # laser, position, velocity, time, energy, role, neighbours, pois, sectors, coverage
    muav = n_beams + 2 + 2 + 1 + 3 + 2 + o.neighbour_slots * len(NEIGHBOUR_FEATURES) \
        + o.poi_slots * len(POI_FEATURES) + o.sectors + o.coverage_grid**2
    # laser, position, velocity, time, role, neighbours, team, coverage
    cuav = n_beams + 2 + 2 + 1 + 2 + o.neighbour_slots * len(NEIGHBOUR_FEATURES) \
        + profile.team.muavs * len(TEAM_FEATURES) + o.coverage_grid**2
    specs = observation_specs(profile)
    assert (specs["muav"].size, specs["cuav"].size) == (muav, cuav)
    # 16 + 5 + 3 + 2 + 2 * 9 + 8 * 4 + 8 + 8 * 8 and 16 + 5 + 2 + 2 * 9 + 2 * 6 + 8 * 8, today
    assert (muav, cuav) == (148, 117)


@pytest.mark.parametrize("role", ["muav", "cuav"])
def test_observation_fields_tile_the_vector_without_gaps_or_overlaps(profile, role):
    spec = observation_specs(profile)[role]
    stop = 0
    for f in spec.fields:
        sl = spec.slice(f.name)
        assert (sl.start, sl.stop) == (stop, stop + f.size)
        stop = sl.stop
    assert stop == spec.size
    assert len({f.name for f in spec.fields}) == len(spec.fields)
    as_dict = spec.to_dict()
    assert as_dict["size"] == spec.size
    assert [(d["start"], d["stop"]) for d in as_dict["fields"]] == [
        (spec.slice(f.name).start, spec.slice(f.name).stop) for f in spec.fields
    ]


def test_asking_for_a_field_the_role_does_not_have_names_it(profile):
    with pytest.raises(KeyError, match="energy"):
        observation_specs(profile)["cuav"].slice("energy")


def test_the_team_block_grows_with_the_team():
    big = load_profile("paper-2m1c", team="4m2c")
    assert observation_specs(big)["cuav"].slice("team").stop - observation_specs(big)["cuav"].offset("team") \
        == 4 * len(TEAM_FEATURES)


def test_the_env_observations_have_the_spec_sizes(profile):
    env = BatchedEnv(profile, num_envs=2, seed=0)
    obs = env.reset(seeds=[0, 1])
    assert obs.muav.shape == (2, 2, 148) and obs.cuav.shape == (2, 1, 117)
    assert obs.graph.shape == (2, 3, len(GRAPH_SLOTS), N_NBR) and obs.graph_mask.shape == (2, 3, 2)
    assert env.obs_sizes == {"muav": 148, "cuav": 117, "slots": 2, "node": N_NBR}
    # the position block is (x / W, y / H) of the UAV itself
    pos = observation_specs(profile)["muav"].slice("position")
    np.testing.assert_allclose(obs.muav[:, :, pos], env.state.pos[:, :2] / 16.0, rtol=1e-6)


# --- encoding a hand-built perception ------------------------------------------------------------
# The encoders take the arrays a flying agent would assemble. ``others`` lists every UAV of the
# team, self included (masked out by ``ok``); roles are 0 for MUAVs and 1 for CUAVs.


class Perception:
    """One UAV's perception, with the dtypes the batched env passes to the encoders."""

    def __init__(self, profile, pos=(8.0, 8.0), vel=(0.0, 0.0), t=0.0, energy=(100.0, 0.0, 0.0),
                 others=(), pois=()):
        n_beams = profile.sensors.laser_beams
        self.laser = np.full(n_beams, profile.view_range)
        self.pos = np.array(pos, dtype=np.float64)
        self.vel = np.array(vel, dtype=np.float64)
        self.t = float(t)
        self.energy = np.array(energy, dtype=np.float64)
        # others: (x, y, vx, vy, battery, role, ok)
        rows = list(others)
        self.o_pos = np.array([r[0:2] for r in rows], dtype=np.float64).reshape(-1, 2)
        self.o_vel = np.array([r[2:4] for r in rows], dtype=np.float64).reshape(-1, 2)
        self.o_batt = np.array([r[4] for r in rows], dtype=np.float64)
        self.o_chg = np.zeros(len(rows))
        self.o_role = np.array([r[5] for r in rows], dtype=np.int64)
        self.o_ok = np.array([r[6] for r in rows], dtype=bool)
        # pois: (x, y, data, ok)
        prow = list(pois)
        self.p_pos = np.array([r[0:2] for r in prow], dtype=np.float64).reshape(-1, 2)
        self.p_data = np.array([r[2] for r in prow], dtype=np.float64)
        self.p_ok = np.array([r[3] for r in prow], dtype=bool)
        size = scratch_size(profile)
        self.scratch_f = np.zeros(size)
        self.scratch_i = np.zeros(size, dtype=np.int64)
        g = profile.observation.coverage_grid
        self.visited = np.zeros((g, g), dtype=bool)


def encode_as_muav(profile, per):
    spec = observation_specs(profile)["muav"]
    out = np.full(spec.size, np.nan, dtype=np.float32)   # every entry must be written
    graph = np.full((2, N_NBR), np.nan, dtype=np.float32)
    mask = np.zeros(2, dtype=bool)
    nearest = encode_muav(out, graph, mask, obs_params(profile), per.laser, per.pos, per.vel, per.t,
                          per.energy, per.o_pos, per.o_vel, per.o_batt, per.o_chg, per.o_role, per.o_ok,
                          per.p_pos, per.p_data, per.p_ok, per.visited, per.scratch_f, per.scratch_i)
    return spec, out, graph, mask, nearest


def encode_as_cuav(profile, per, team_pos, team_energy, team_ok):
    spec = observation_specs(profile)["cuav"]
    out = np.full(spec.size, np.nan, dtype=np.float32)
    graph = np.full((2, N_NBR), np.nan, dtype=np.float32)
    mask = np.zeros(2, dtype=bool)
    encode_cuav(out, graph, mask, obs_params(profile), per.laser, per.pos, per.vel, per.t,
                per.o_pos, per.o_vel, per.o_batt, per.o_chg, per.o_role, per.o_ok,
                np.asarray(team_pos, dtype=np.float64), np.asarray(team_energy, dtype=np.float64),
                np.asarray(team_ok, dtype=bool), per.visited, per.scratch_f, per.scratch_i)
    return spec, out, graph, mask


SELF = (8.0, 8.0, 0.0, 0.0, 1.0, 0, False)   # the encoding UAV itself, at (8, 8), masked out


def test_own_state_is_normalised_by_workspace_step_length_horizon_and_battery(profile):
    per = Perception(profile, pos=(4.0, 12.0), vel=(0.13, -0.065), t=350, energy=(50.0, 25.0, 75.0),
                     others=[SELF])
    per.laser[0] = 2.0
    spec, out, _, _, _ = encode_as_muav(profile, per)
    assert out[spec.slice("laser")][0] == pytest.approx(0.5)        # 2 / view range 4
    assert out[spec.slice("laser")][1:] == pytest.approx(1.0)       # free beams read 1
    assert out[spec.slice("position")] == pytest.approx([0.25, 0.75])   # 4 / 16, 12 / 16
    assert out[spec.slice("velocity")] == pytest.approx([1.0, -0.5])    # over step length 0.13
    assert out[spec.slice("time")] == pytest.approx([0.5])              # 350 / 700
    assert out[spec.slice("energy")] == pytest.approx([0.5, 0.25, 0.75])  # over battery_max 100
    assert out[spec.slice("role")].tolist() == [1.0, 0.0]


# PoIs around a MUAV at (8, 8), view range 4:
#   0: (9, 8)     1 away, 0.6 data         -> slot 0: (1/4, 0, 0.6, 1)
#   1: (8.5, 8)   0.5 away but empty       -> excluded
#   2: (8, 8.5)   0.5 away but not known   -> excluded
#   3: (7, 6)     sqrt(5) = 2.24 away, 0.4 -> slot 1: (-1/4, -2/4, 0.4, 1)
#   4: (13, 8)    5 away, out of view      -> excluded
#   5: (12, 8)    exactly 4 away, 1.0      -> slot 2: (1, 0, 1.0, 1): the view boundary counts
POIS = [(9.0, 8.0, 0.6, True), (8.5, 8.0, 0.0, True), (8.0, 8.5, 0.9, False), (7.0, 6.0, 0.4, True),
        (13.0, 8.0, 1.0, True), (12.0, 8.0, 1.0, True)]


def test_pois_in_view_fill_slots_nearest_first_with_offsets_over_view_range(profile):
    per = Perception(profile, others=[SELF], pois=POIS)
    spec, out, _, _, nearest = encode_as_muav(profile, per)
    slots = out[spec.slice("pois")].reshape(profile.observation.poi_slots, len(POI_FEATURES))
    assert slots[0] == pytest.approx([0.25, 0.0, 0.6, 1.0])
    assert slots[1] == pytest.approx([-0.25, -0.5, 0.4, 1.0])
    assert slots[2] == pytest.approx([1.0, 0.0, 1.0, 1.0])
    assert (slots[3:] == 0.0).all()          # unused slots are zero, present = 0
    assert nearest == 0                     # the index of the nearest PoI with data in view


def test_no_poi_in_view_gives_empty_slots_and_no_target(profile):
    per = Perception(profile, others=[SELF], pois=[(13.0, 8.0, 1.0, True), (8.5, 8.0, 0.0, True)])
    spec, out, _, _, nearest = encode_as_muav(profile, per)
    assert (out[spec.slice("pois")] == 0.0).all()
    assert (out[spec.slice("sectors")] == 0.0).all()
    assert nearest == -1


def test_sectors_sum_the_data_in_view_by_world_angle(profile):
    # norm: 100 PoIs * (pi * 4^2) / (16 * 16) / 8 sectors * data max 1 = 25 pi / 32.
    # PoIs 0 and 5 lie at angle 0 (sector 0): 0.6 + 1.0; PoI 3 at atan2(-2, -1) = 243 deg (sector 5): 0.4
    norm = 25.0 * math.pi / 32.0
    per = Perception(profile, others=[SELF], pois=POIS)
    spec, out, _, _, _ = encode_as_muav(profile, per)
    expected = np.zeros(8)
    expected[0], expected[5] = 1.6 / norm, 0.4 / norm
    assert out[spec.slice("sectors")] == pytest.approx(expected)


def test_neighbours_in_view_fill_slots_nearest_first_and_make_the_local_graph(profile):
    # MUAV 0 at (8, 8); MUAV 1 at (8, 11), 3 away, battery 0.7, flying -y; CUAV at (9.5, 8), 1.5 away
    others = [SELF, (8.0, 11.0, 0.0, -0.13, 0.7, 0, True), (9.5, 8.0, 0.13, 0.0, 1.0, 1, True)]
    per = Perception(profile, others=others)
    spec, out, graph, mask, _ = encode_as_muav(profile, per)
    slots = out[spec.slice("neighbours")].reshape(profile.observation.neighbour_slots, N_NBR)
    #                 dx     dy    dist   vx    vy   batt muav cuav present
    cuav = [0.375, 0.0, 0.375, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0]
    muav = [0.0, 0.75, 0.75, 0.0, -1.0, 0.7, 1.0, 0.0, 1.0]
    assert slots[0] == pytest.approx(cuav)
    assert slots[1] == pytest.approx(muav)
    assert mask.tolist() == [True, True]
    assert graph[0] == pytest.approx(muav)   # closest_muav
    assert graph[1] == pytest.approx(cuav)   # closest_cuav


def test_no_neighbour_in_view_leaves_the_graph_masked_and_zero(profile):
    others = [SELF, (14.0, 14.0, 0.0, 0.0, 0.5, 0, True), (1.0, 1.0, 0.0, 0.0, 1.0, 1, True)]
    per = Perception(profile, others=others, pois=POIS)
    spec, out, graph, mask, _ = encode_as_muav(profile, per)
    assert mask.tolist() == [False, False]
    assert (graph == 0.0).all()
    assert (out[spec.slice("neighbours")] == 0.0).all()
    assert not np.isnan(out).any()


def test_the_local_graph_holds_the_closest_uav_of_each_type():
    profile = load_profile("paper-2m1c", team="4m2c")
    others = [
        SELF,
        (8.0, 13.0, 0.0, 0.0, 0.9, 0, True),    # MUAV 1: 5 away, out of view
        (6.5, 8.0, 0.0, 0.0, 0.8, 0, True),     # MUAV 2: 1.5 away  <- closest MUAV
        (8.0, 8.5, 0.0, 0.0, 0.1, 0, False),    # MUAV 3: 0.5 away but lost
        (8.0, 6.0, 0.0, 0.0, 1.0, 1, True),     # CUAV 4: 2 away
        (9.0, 8.0, 0.0, 0.0, 1.0, 1, True),     # CUAV 5: 1 away    <- closest CUAV, closest of all
    ]
    per = Perception(profile, others=others)
    spec, out, graph, mask, _ = encode_as_muav(profile, per)
    assert mask.tolist() == [True, True]
    assert graph[0] == pytest.approx([-0.375, 0.0, 0.375, 0.0, 0.0, 0.8, 1.0, 0.0, 1.0])
    assert graph[1] == pytest.approx([0.25, 0.0, 0.25, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0])
    # the two neighbour slots: CUAV 5 (1 away), then MUAV 2 (1.5 away)
    slots = out[spec.slice("neighbours")].reshape(profile.observation.neighbour_slots, N_NBR)
    assert slots[0, :3] == pytest.approx([0.25, 0.0, 0.25])
    assert slots[1, :3] == pytest.approx([-0.375, 0.0, 0.375])


def test_a_cuav_sees_every_muav_over_the_team_link_beyond_its_view(profile):
    # CUAV at (8, 8). MUAV 0 at (12, 11): 5 away, out of view, but on the team link:
    # (50, 20) energy over 100, offsets (4, 3) and distance 5 over the diagonal 16 sqrt(2).
    # MUAV 1 is lost: its block is zero.
    diag = 16.0 * math.sqrt(2.0)
    others = [(12.0, 11.0, 0.0, 0.0, 0.5, 0, True), (3.0, 3.0, 0.0, 0.0, 0.2, 0, False),
              (8.0, 8.0, 0.0, 0.0, 1.0, 1, False)]
    per = Perception(profile, t=70, others=others)
    spec, out, graph, mask = encode_as_cuav(profile, per, [[12.0, 11.0], [3.0, 3.0]],
                                            [[50.0, 20.0], [20.0, 0.0]], [True, False])
    team = out[spec.slice("team")].reshape(2, len(TEAM_FEATURES))
    assert team[0] == pytest.approx([0.5, 0.2, 4 / diag, 3 / diag, 5 / diag, 1.0])
    assert (team[1] == 0.0).all()
    assert out[spec.slice("role")].tolist() == [0.0, 1.0]
    assert out[spec.slice("time")] == pytest.approx([0.1])
    assert mask.tolist() == [False, False]      # nobody in view: the graph stays local
    assert (graph == 0.0).all()
    assert not np.isnan(out).any()


def test_coverage_map_marks_the_cells_muavs_have_been_in(profile):
    from hgam_fly.env.batched import BatchedEnv

    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    env.reset(seeds=[3])
    g = profile.observation.coverage_grid
    cell = profile.world.size[0] / g                      # 2 units
    start = env.state.pos[0, :2].copy()
    spec = observation_specs(profile)["muav"]
    cov = env.step(np.zeros((1, 3, 2))).obs.muav[0, 0, spec.slice("coverage")]
    visited = {(int(x // cell), int(y // cell)) for x, y in start}
    for iy in range(g):
        for ix in range(g):
            assert cov[iy * g + ix] == (0.0 if (ix, iy) in visited else 1.0)
    # the CUAV's own position does not count: only MUAVs collect
    assert cov.sum() == g * g - len(visited)
