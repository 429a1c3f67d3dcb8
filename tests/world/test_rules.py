"""The mission's rules (hgam_fly/world/rules.py and the end conditions of the batched step),
on scenes small enough to work out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.world.rules import apply_energy, charge_targets, collect, dilemma, jain
from hgam_fly.world.step import TERMS

# --- collection ----------------------------------------------------------------------------------


def run_collect(profile, muav_pos, poi_pos, poi_data, muav_ok=None, poi_ok=None):
    """One step of :func:`collect`; returns (collected per MUAV, remaining data per PoI)."""
    muav_pos = np.asarray(muav_pos, dtype=np.float64)
    poi_pos = np.asarray(poi_pos, dtype=np.float64)
    data = np.asarray(poi_data, dtype=np.float64).copy()
    m, p = len(muav_pos), len(poi_pos)
    muav_ok = np.ones(m, dtype=bool) if muav_ok is None else np.asarray(muav_ok)
    poi_ok = np.ones(p, dtype=bool) if poi_ok is None else np.asarray(poi_ok)
    got = np.zeros(m)
    collect(muav_pos, muav_ok, poi_pos, data, poi_ok, profile.muav.sensing_radius,
            profile.pois.collect_rate, got, np.zeros(m, dtype=bool))
    return got, data


def test_one_muav_collects_min_rate_data_from_every_poi_in_range(profile):
    # sensing radius 1.0, rate 0.2 (paper). Three PoIs within 1 of (5, 5) holding 0.5, 0.1, 1.0:
    # it takes min(0.2, 0.5) + min(0.2, 0.1) + min(0.2, 1.0) = 0.2 + 0.1 + 0.2 = 0.5
    assert profile.muav.sensing_radius == 1.0 and profile.pois.collect_rate == 0.2
    got, left = run_collect(profile, [[5.0, 5.0]], [[5.5, 5.0], [5.0, 4.2], [4.4, 5.6]], [0.5, 0.1, 1.0])
    assert got[0] == pytest.approx(0.5)
    np.testing.assert_allclose(left, [0.3, 0.0, 0.8])


def test_a_poi_out_of_range_gives_nothing(profile):
    got, left = run_collect(profile, [[5.0, 5.0]], [[6.5, 5.0]], [1.0])
    assert got[0] == 0.0
    assert left[0] == 1.0


def test_a_poi_at_exactly_the_sensing_radius_is_in_range(profile):
    # distance 1.0 == sensing radius counts; 1.0001 does not
    got, left = run_collect(profile, [[5.0, 5.0]], [[6.0, 5.0], [5.0, 6.0001]], [1.0, 1.0])
    assert got[0] == pytest.approx(0.2)
    np.testing.assert_allclose(left, [0.8, 1.0])


def test_two_muavs_sharing_a_poi_split_its_rate_equally(profile):
    # the cap is the PoI's: 0.2 per step in all, 0.1 to each MUAV (not 0.2 each)
    got, left = run_collect(profile, [[5.0, 5.0], [6.0, 5.0]], [[5.5, 5.0]], [1.0])
    np.testing.assert_allclose(got, [0.1, 0.1])
    assert left[0] == pytest.approx(0.8)


def test_two_muavs_sharing_a_nearly_empty_poi_split_what_is_left(profile):
    # 0.06 left < rate: 0.03 each, the PoI is emptied and never goes negative
    got, left = run_collect(profile, [[5.0, 5.0], [6.0, 5.0]], [[5.5, 5.0]], [0.06])
    np.testing.assert_allclose(got, [0.03, 0.03])
    assert left[0] == 0.0


def test_shared_and_own_pois_add_up(profile):
    # MUAV 0 alone on PoI A (0.5), both on PoI B (1.0): MUAV 0 gets 0.2 + 0.1, MUAV 1 gets 0.1
    got, left = run_collect(profile, [[5.0, 5.0], [6.5, 5.0]], [[4.5, 5.0], [5.75, 5.0]], [0.5, 1.0])
    np.testing.assert_allclose(got, [0.3, 0.1])
    np.testing.assert_allclose(left, [0.3, 0.8])


def test_lost_muavs_and_inactive_pois_do_not_take_part(profile):
    # MUAV 1 is lost: MUAV 0 takes the whole 0.2 of the shared PoI; the inactive PoI keeps its data
    got, left = run_collect(profile, [[5.0, 5.0], [6.0, 5.0]], [[5.5, 5.0], [5.0, 5.5]], [1.0, 1.0],
                            muav_ok=[True, False], poi_ok=[True, False])
    np.testing.assert_allclose(got, [0.2, 0.0])
    np.testing.assert_allclose(left, [0.8, 1.0])


# --- charging targets ----------------------------------------------------------------------------


def run_targets(profile, cuav_pos, muav_pos, cuav_ok=None, muav_ok=None):
    cuav_pos = np.asarray(cuav_pos, dtype=np.float64)
    muav_pos = np.asarray(muav_pos, dtype=np.float64)
    c, m = len(cuav_pos), len(muav_pos)
    cuav_ok = np.ones(c, dtype=bool) if cuav_ok is None else np.asarray(cuav_ok)
    muav_ok = np.ones(m, dtype=bool) if muav_ok is None else np.asarray(muav_ok)
    out = np.zeros(c, dtype=np.int64)
    charge_targets(cuav_pos, cuav_ok, muav_pos, muav_ok, profile.cuav.charging_radius, out)
    return list(out)


def test_a_cuav_charges_the_closest_muav_in_range(profile):
    # charging radius 1.5 (paper); MUAV 0 is 1.0 away, MUAV 1 is 0.5 away -> MUAV 1
    assert profile.cuav.charging_radius == 1.5
    assert run_targets(profile, [[5.0, 5.0]], [[6.0, 5.0], [5.0, 5.5]]) == [1]


def test_a_cuav_with_no_muav_in_range_charges_nobody(profile):
    # 2.0 and 1.6 away, both beyond 1.5
    assert run_targets(profile, [[5.0, 5.0]], [[7.0, 5.0], [5.0, 6.6]]) == [-1]


def test_a_muav_at_exactly_the_charging_radius_is_in_range(profile):
    assert run_targets(profile, [[5.0, 5.0]], [[6.5, 5.0]]) == [0]


def test_charging_ties_go_to_the_lower_index(profile):
    # both MUAVs exactly 1.0 away
    assert run_targets(profile, [[5.0, 5.0]], [[6.0, 5.0], [4.0, 5.0]]) == [0]
    assert run_targets(profile, [[5.0, 5.0]], [[4.0, 5.0], [6.0, 5.0], [5.0, 4.0]]) == [0]


def test_lost_uavs_neither_charge_nor_get_charged(profile):
    # the closest MUAV (index 1) is lost -> MUAV 0; a lost CUAV charges nobody
    assert run_targets(profile, [[5.0, 5.0], [5.0, 5.0]], [[6.0, 5.0], [5.0, 5.5]],
                       cuav_ok=[True, False], muav_ok=[True, False]) == [0, -1]


def test_each_cuav_picks_its_own_closest_muav(profile):
    assert run_targets(profile, [[5.0, 5.0], [10.0, 5.0]], [[5.5, 5.0], [9.0, 5.0]]) == [0, 1]


# --- energy and charging delivery ----------------------------------------------------------------


def run_energy(demand, target, e_rem, e0=0.5, battery_max=10.0, e_chg=None, e_con=None):
    """One call of :func:`apply_energy` on fresh arrays; returns every output by name."""
    demand = np.asarray(demand, dtype=np.float64)
    target = np.asarray(target, dtype=np.int64)
    m, c = len(demand), len(target)
    e_rem = np.asarray(e_rem, dtype=np.float64).copy()
    e_chg = np.zeros(m) if e_chg is None else np.asarray(e_chg, dtype=np.float64).copy()
    e_con = np.zeros(m) if e_con is None else np.asarray(e_con, dtype=np.float64).copy()
    stored, wasted = np.zeros(c), np.zeros(c)
    depleted = np.zeros(m, dtype=bool)
    apply_energy(demand, target, e0, battery_max, e_rem, e_chg, e_con, stored, wasted, depleted,
                 np.zeros(m), np.zeros(m))
    return {"e_rem": e_rem, "e_chg": e_chg, "e_con": e_con, "stored": stored, "wasted": wasted,
            "depleted": depleted}


def test_demand_is_taken_from_the_battery():
    r = run_energy([0.25], [], [8.0])
    assert r["e_rem"][0] == 7.75
    assert r["e_con"][0] == 0.25
    assert not r["depleted"][0]


def test_charging_a_full_battery_is_wasted():
    # full (10 of 10), hovering (no demand): the CUAV's 0.5 has nowhere to go
    r = run_energy([0.0], [0], [10.0])
    assert r["e_rem"][0] == 10.0 and r["e_chg"][0] == 0.0
    assert r["stored"][0] == 0.0 and r["wasted"][0] == 0.5


def test_charge_arrives_in_the_same_step_as_the_demand():
    # full, uses 0.25, then 0.5 arrives: room 0.25 is stored, 0.25 wasted, battery back at 10
    r = run_energy([0.25], [0], [10.0])
    assert r["e_rem"][0] == 10.0
    assert r["e_chg"][0] == 0.25 and r["e_con"][0] == 0.25
    assert r["stored"][0] == 0.25 and r["wasted"][0] == 0.25


def test_partial_waste_is_shared_between_two_cuavs_in_proportion():
    # 9.5 of 10 and hovering: two CUAVs send 0.5 each (1.0), only 0.5 fits.
    # each sent half of the 1.0, so each stored 0.25 and wasted 0.25
    r = run_energy([0.0], [0, 0], [9.5])
    assert r["e_rem"][0] == 10.0 and r["e_chg"][0] == 0.5
    np.testing.assert_allclose(r["stored"], [0.25, 0.25])
    np.testing.assert_allclose(r["wasted"], [0.25, 0.25])


def test_a_cuav_charging_nobody_stores_and_wastes_nothing():
    r = run_energy([0.0, 0.0], [-1, 1], [5.0, 5.0])
    np.testing.assert_allclose(r["stored"], [0.0, 0.5])
    np.testing.assert_allclose(r["wasted"], [0.0, 0.0])
    np.testing.assert_allclose(r["e_rem"], [5.0, 5.5])


def test_a_battery_drained_below_zero_consumes_only_what_it_had_and_is_depleted():
    # 0.25 left, demand 0.75: consumed 0.25 (not 0.75), battery at 0, depleted
    r = run_energy([0.75], [], [0.25])
    assert r["e_rem"][0] == 0.0
    assert r["e_con"][0] == 0.25
    assert r["depleted"][0]


def test_a_battery_reaching_exactly_zero_is_depleted():
    r = run_energy([0.5], [], [0.5])
    assert r["e_rem"][0] == 0.0 and r["e_con"][0] == 0.5 and r["depleted"][0]


def test_charge_too_small_to_save_a_battery_is_still_consumed():
    # 0.25 left, demand 1.0, 0.5 arrives: 0.25 + 0.5 < 1.0 -> depleted, consumed 0.25 + 0.5 = 0.75
    r = run_energy([1.0], [0], [0.25])
    assert r["depleted"][0] and r["e_rem"][0] == 0.0
    assert r["e_chg"][0] == 0.5 and r["e_con"][0] == 0.75
    assert r["stored"][0] == 0.5 and r["wasted"][0] == 0.0


def test_charge_arriving_in_time_saves_a_battery():
    # 0.25 left, demand 0.5, 0.5 arrives: 0.25 - 0.5 + 0.5 = 0.25, not depleted
    r = run_energy([0.5], [0], [0.25])
    assert not r["depleted"][0]
    assert r["e_rem"][0] == 0.25 and r["e_con"][0] == 0.5 and r["e_chg"][0] == 0.5


@pytest.mark.parametrize(("demand", "target", "e_rem"), [
    ([0.75], [], [0.25]), ([1.0], [0], [0.25]), ([0.0], [0, 0], [9.5]), ([0.25, 3.0], [1, 1], [10.0, 2.0]),
])
def test_remaining_is_initial_plus_charged_minus_consumed_after_every_call(demand, target, e_rem):
    # start from a history: 4 charged, 6 consumed so far
    init = np.asarray(e_rem) - 4.0 + 6.0
    r = run_energy(demand, target, e_rem, e_chg=[4.0] * len(e_rem), e_con=[6.0] * len(e_rem))
    np.testing.assert_allclose(r["e_rem"], init + r["e_chg"] - r["e_con"])
    np.testing.assert_allclose(r["stored"] + r["wasted"], np.where(np.asarray(target) >= 0, 0.5, 0.0))


# --- dilemma (rotation loops) --------------------------------------------------------------------


def ring(positions, window):
    """The history ring after pushing ``positions`` in order: (hist (W, 2), n_hist)."""
    hist = np.zeros((window, 2))
    for n, p in enumerate(positions):
        hist[n % window] = p
    return hist, len(positions)


def test_straight_motion_is_not_a_dilemma():
    hist, n = ring([(0.0, 0.0), (0.13, 0.0), (0.26, 0.0)], 20)
    assert not dilemma(np.array([0.39, 0.0]), hist, n)


def test_a_180_degree_reversal_is_a_dilemma():
    # back at (0.13, 0): 0 from where it was 2 steps ago, 0.13 from the last position
    hist, n = ring([(0.0, 0.0), (0.13, 0.0), (0.26, 0.0)], 20)
    assert dilemma(np.array([0.13, 0.0]), hist, n)


def test_hovering_is_not_a_dilemma():
    hist, n = ring([(0.0, 0.0), (0.13, 0.0), (0.13, 0.0)], 20)
    assert not dilemma(np.array([0.13, 0.0]), hist, n)


def test_a_right_angle_turn_is_not_a_dilemma():
    # 0.13 * sqrt(2) = 0.18 from 2 steps ago, more than the 0.13 step
    hist, n = ring([(0.0, 0.0), (0.13, 0.0)], 20)
    assert not dilemma(np.array([0.13, 0.13]), hist, n)


def test_no_dilemma_before_two_positions_are_known():
    hist, n = ring([(0.13, 0.0)], 20)
    assert not dilemma(np.array([0.0, 0.0]), hist, n)


def test_a_loop_closes_into_a_dilemma_only_within_the_window():
    # a unit square (0,0) -> (1,0) -> (1,1) -> (0,1) -> back to (0,0), 4 steps after leaving it
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    back = np.array([0.0, 0.0])
    hist, n = ring(square, 4)   # window 4 still holds (0, 0)
    assert dilemma(back, hist, n)
    hist, n = ring(square, 3)   # window 3 has dropped it; (1, 0) is exactly one step away, not closer
    assert not dilemma(back, hist, n)


# --- Jain's index --------------------------------------------------------------------------------


@pytest.mark.parametrize(("values", "expected"), [
    ([1.0, 1.0, 1.0], 1.0),           # equal shares
    ([1.0, 0.0, 0.0], 1.0 / 3.0),     # 1^2 / (3 * 1)
    ([1.0, 2.0], 0.9),                # 3^2 / (2 * 5)
    ([0.0, 0.0, 0.0], 1.0),           # all-zero: 1 by our convention (paper Table 3, F = 1 at D = 0)
])
def test_jain_index_of_known_vectors(values, expected):
    values = np.asarray(values)
    assert jain(values, np.ones(len(values), dtype=bool)) == pytest.approx(expected)


def test_jain_index_counts_only_masked_entries():
    # [1, 2] of [1, 5, 2]
    assert jain(np.array([1.0, 5.0, 2.0]), np.array([True, False, True])) == pytest.approx(0.9)
    assert jain(np.array([1.0, 5.0]), np.zeros(2, dtype=bool)) == 1.0


# --- end conditions in the batched step ----------------------------------------------------------


def hover(env):
    return np.zeros((env.num_envs, env.n_uav, 2))


@pytest.mark.parametrize("obstacle", ["wall", "cylinder", "box"])
def test_clearance_of_exactly_the_uav_radius_is_a_collision(open_env, obstacle):
    env, s = open_env, open_env.state
    assert env.profile.uav.radius == 0.2
    if obstacle == "wall":
        s.pos[0, 0] = (0.2, 8.0)                  # 0.2 from the wall x = 0
    elif obstacle == "cylinder":
        s.cyl[0, 0], s.cyl_on[0, 0] = (8.0, 8.0, 0.3), True
        s.pos[0, 0] = (8.5, 8.0)                  # 0.5 - 0.3 = 0.2 from the surface
    else:
        s.box[0, 0], s.box_on[0, 0] = (8.0, 8.0, 0.3, 0.3), True
        s.pos[0, 0] = (8.5, 8.0)                  # 0.2 from the east face x = 8.3
    result = env.step(hover(env))
    assert result.terminated[0] and not result.truncated[0]
    assert [e.cause for e in result.episodes] == ["collision"]
    assert result.terms[0, 0, TERMS.index("collision")] == -env.profile.rewards.collision


def test_clearance_beyond_the_uav_radius_is_no_collision(open_env):
    env = open_env
    env.state.pos[0, 0] = (0.25, 8.0)
    result = env.step(hover(env))
    assert not result.terminated[0]
    assert result.episodes == []
    assert result.terms[0, 0, TERMS.index("collision")] == 0.0


def test_a_cuav_hitting_a_wall_ends_the_episode_too(open_env):
    env = open_env
    env.state.pos[0, 2] = (8.0, 15.9)   # 0.1 from the top wall
    result = env.step(hover(env))
    assert result.terminated[0]
    assert result.episodes[0].cause == "collision"
    assert result.terms[0, 2, TERMS.index("collision")] == -env.profile.rewards.collision


def test_an_empty_battery_ends_the_episode(open_env):
    env, s = open_env, open_env.state
    s.pos[0, 2] = (14.0, 14.0)   # the CUAV is far away: no rescue
    s.e_rem[0, 0] = 0.1          # less than one step of flight (kappa * step = 1.8 * 0.13 = 0.234)
    action = hover(env)
    action[0, 0] = (1.0, 0.0)
    result = env.step(action)
    assert result.terminated[0] and not result.truncated[0]
    assert [e.cause for e in result.episodes] == ["depleted"]
    assert s.e_rem[0, 0] == 0.0
    assert s.e_con[0, 0] == pytest.approx(0.1)   # only what was there
    assert result.info["depleted"].tolist() == [[True, False]]   # which MUAV ran dry (the learner's signal)


def test_the_step_limit_truncates_the_episode(open_env):
    env, s = open_env, open_env.state
    s.t[0] = env.profile.world.max_steps - 1
    result = env.step(hover(env))
    assert result.truncated[0] and not result.terminated[0]
    assert [(e.cause, e.length) for e in result.episodes] == [("time limit", 700)]


def test_a_step_costs_beta_times_data_plus_kappa_times_distance(open_env):
    # one PoI with 0.5 data 0.5 east of MUAV 0, in range before and after a step east:
    # Ed = beta * c + kappa * l = 0.5 * 0.2 + 1.8 * 0.13 = 0.1 + 0.234 = 0.334
    env, s = open_env, open_env.state
    assert (env.profile.energy.beta, env.profile.energy.kappa) == (0.5, 1.8)
    s.poi_on[:] = False
    s.poi_pos[0, 0], s.poi_data0[0, 0], s.poi_data[0, 0], s.poi_on[0, 0] = (8.5, 8.0), 0.5, 0.5, True
    s.pos[0, 0], s.pos[0, 1], s.pos[0, 2] = (8.0, 8.0), (4.0, 12.0), (12.0, 4.0)   # nobody charges
    action = hover(env)
    action[0, 0] = (1.0, 0.0)
    result = env.step(action)
    assert result.info["collected"][0].tolist() == pytest.approx([0.2, 0.0])
    assert s.e_con[0].tolist() == pytest.approx([0.334, 0.0])       # the hovering MUAV 1 spends nothing
    assert s.e_rem[0, 0] == pytest.approx(100.0 - 0.334)
    assert s.poi_data[0, 0] == pytest.approx(0.3)


def test_the_cuav_charges_its_closest_muav_in_the_batched_step(open_env):
    env, s = open_env, open_env.state
    s.poi_on[:] = False                      # no collection: hovering MUAVs use no energy
    s.pos[0, 0], s.pos[0, 1], s.pos[0, 2] = (5.0, 5.0), (7.4, 5.0), (6.0, 5.0)   # 1.0 and 1.4 away
    s.e_rem[0, 0] = 50.0
    result = env.step(hover(env))
    assert result.info["charge_target"][0].tolist() == [0]
    assert result.info["stored"][0, 0] == pytest.approx(0.4)   # e0 = 0.4
    assert s.e_rem[0, 0] == pytest.approx(50.4)
    assert s.e_rem[0, 1] == env.profile.energy.battery_initial
    assert s.c_active[0, 0] == 1
    assert result.terms[0, 2, TERMS.index("charge")] > 0.0


def test_a_reversal_back_to_the_start_position_is_a_dilemma(open_env):
    # start -> one step east -> back to start: on the second step the MUAV is 0 from where it was
    # 2 steps ago (its start) and 0.13 from where it was 1 step ago
    env = open_env
    flags = []
    for heading in [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.0)]:
        action = hover(env)
        action[0, 0] = heading
        flags.append(bool(env.step(action).info["dilemma"][0, 0]))
    assert flags == [False, True, True]


def test_straight_flight_from_the_start_is_never_a_dilemma(open_env):
    env = open_env
    env.state.pos[0, 0] = (4.0, 8.0)
    action = hover(env)
    action[0, 0] = (1.0, 0.0)
    flags = [bool(env.step(action).info["dilemma"][0, 0]) for _ in range(30)]
    assert flags == [False] * 30
