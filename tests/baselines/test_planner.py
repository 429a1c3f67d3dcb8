"""The pre-planned baseline (hgam_fly/baselines/planner.py): what it plans, that it keeps to the
plan, and that the plan is a good one. Seeds here are tuning seeds (>= 100000), never the
evaluation seeds 0..999."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from hgam_fly.baselines.planner import PlannerPolicy
from hgam_fly.baselines.planner.execution import certify
from hgam_fly.baselines.planner.navmap import nav_graph, nav_nodes, plan_route
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.evaluation.runner import evaluate
from hgam_fly.profile import Profile, load_profile
from hgam_fly.registry import make_policy
from hgam_fly.world.geometry import beam_directions

SEEDS = [100000, 100001, 100002]


@pytest.fixture(scope="module")
def planned(profile: Profile):
    """Three paper-2m1c worlds with their plans, before the first step."""
    env = BatchedEnv(profile, num_envs=len(SEEDS), seed=0, auto_reset=False)
    obs = env.reset(seeds=SEEDS)
    policy = PlannerPolicy(profile)
    policy.reset(env, np.arange(len(SEEDS)))
    return env, obs, policy


def stops_of(plan, j: int) -> np.ndarray:
    return plan.routes[j][plan.is_stop[j]]


# --- the plan ------------------------------------------------------------------------------------


def test_make_policy_builds_the_planner(profile):
    assert make_policy("planner", profile).name == "planner"


def test_every_initial_poi_lies_within_sensing_radius_of_some_stop(planned, profile):
    env, _, policy = planned
    s = env.state
    for b, plan in enumerate(policy.plans):
        initial = np.flatnonzero(s.poi_on[b] & (s.poi_data0[b] > 0))
        assert len(plan.skipped_pois) <= 1          # ~3 in 10 000 PoIs cannot be sensed safely
        wanted = np.setdiff1d(initial, plan.skipped_pois)
        stops = np.concatenate([stops_of(plan, j) for j in range(profile.team.muavs)])
        dist = np.linalg.norm(s.poi_pos[b][wanted][:, None] - stops[None], axis=-1).min(1)
        assert dist.max() <= profile.muav.sensing_radius
        # The stops' PoI lists partition the planned PoIs, each in range of its own stop.
        listed = []
        for j in range(profile.team.muavs):
            for stop, pois in zip(stops_of(plan, j), plan.stop_pois[j], strict=True):
                assert np.linalg.norm(s.poi_pos[b][pois] - stop, axis=-1).max() <= profile.muav.sensing_radius
                listed.extend(pois.tolist())
        assert sorted(listed) == wanted.tolist()


def test_workloads_are_balanced_within_a_fifth(planned):
    # Over 200 tuning worlds the rehearsed finishing steps differ by 3% on average, 17% at most.
    _, _, policy = planned
    for plan in policy.plans:
        w = plan.workload
        assert abs(w[0] - w[1]) <= 0.2 * w.max()
        assert w.max() < 0.7 * policy.horizon        # the routes end well before the horizon


def test_the_cuav_schedule_serves_one_muav_at_a_time(planned, profile):
    _, _, policy = planned
    for plan in policy.plans:
        assert plan.cuav_target.shape == (profile.team.cuavs, profile.world.max_steps)
        assert plan.cuav_target.min() >= -1 and plan.cuav_target.max() < profile.team.muavs
        for k in range(profile.team.cuavs):
            slots = plan.slots[plan.slots[:, 0] == k]
            assert (slots[:, 1] < slots[:, 2]).all()
            assert (slots[1:, 1] >= slots[:-1, 2]).all()          # no overlap: one MUAV at a time
            rebuilt = np.full(profile.world.max_steps, -1)
            for _, start, end, muav in slots:
                rebuilt[start:end] = muav
            np.testing.assert_array_equal(rebuilt, plan.cuav_target[k])


def test_the_rehearsed_batteries_never_run_dry(planned):
    _, _, policy = planned
    for plan in policy.plans:
        assert plan.battery.min() > 0.0


# --- geometry worked out by hand -------------------------------------------------------------------


def test_a_leg_blocked_by_a_box_goes_round_the_grown_corners():
    # A 2 x 2 box at (8, 8) between (3, 8) and (13, 8); clearance 0.45 grown by 1.001 -> corners at
    # 8 +- 1.45045. Path: (3, 8) -> (6.54955, 9.45045) -> (9.45045, 9.45045) -> (13, 8):
    # 2 * hypot(3.54955, 1.45045) + 2.9009 = 2 * 3.83446 + 2.9009 = 10.5698. (The tight ring at 0.3,
    # whose edges count 1.1 x, would give 2 * 3.92156 + 1.1 * 2.6006 = 10.7038: longer.)
    cyl, cyl_on = np.zeros((0, 3)), np.zeros(0, bool)
    box, box_on = np.array([[8.0, 8.0, 1.0, 1.0]]), np.ones(1, bool)
    nodes, keep = nav_nodes(cyl, cyl_on, box, box_on, (0.45, 0.3), 16.0, 16.0)
    dist, nxt = nav_graph(nodes, keep, cyl, cyl_on, box, box_on, 0.45, 0.1)
    out = np.zeros(len(nodes) + 2, np.int64)
    length, n = plan_route(3.0, 8.0, 13.0, 8.0, nodes, keep, dist, nxt, cyl, cyl_on, box, box_on, 0.45, 0.45, out)
    assert length == pytest.approx(10.5698, abs=1e-3)
    assert n == 2
    np.testing.assert_allclose(np.abs(nodes[out[:2]] - 8.0), 1.45045, atol=1e-5)


def certify_one(x: float, y: float, heading) -> np.ndarray:
    dirs = beam_directions(16)
    out = np.zeros((1, 1, 2))
    certify(np.array([[[x, y]]]), np.array([[heading]], dtype=float), np.ones((1, 1), bool),
             np.full((1, 1, 16), 4.0), np.zeros((1, 1, 16), bool), dirs, np.zeros((1, 0, 3)),
             np.zeros((1, 0), bool), np.zeros((1, 0, 4)), np.zeros((1, 0), bool), 16.0, 16.0, 0.13, 0.24, out)
    return out[0, 0]


def test_the_safety_filter_turns_the_least_that_keeps_clear_of_a_wall():
    # At x = 0.3 heading into the wall x = 0, a step of 0.13 keeps 0.3 - 0.13 cos(a) from it at a
    # turn of a: 0.17 (0 deg), 0.18 (22.5), 0.208 (45), 0.250 (67.5) -> the first that keeps
    # 0.24 is the beam 67.5 degrees off the heading, at 112.5 or 247.5 degrees.
    got = certify_one(0.3, 8.0, [-1.0, 0.0])
    angle = math.degrees(math.atan2(got[1], got[0])) % 360
    assert angle == pytest.approx(112.5) or angle == pytest.approx(247.5)
    # At x = 0.25 even 67.5 degrees leaves 0.200 < 0.24, and it never turns back: it hovers.
    np.testing.assert_array_equal(certify_one(0.25, 8.0, [-1.0, 0.0]), [0.0, 0.0])
    # Away from the wall the heading passes unchanged.
    np.testing.assert_allclose(certify_one(8.0, 8.0, [0.6, 0.8]), [0.6, 0.8])


# --- execution ---------------------------------------------------------------------------------------


def test_actions_are_unit_headings_or_hovers_and_the_rehearsal_is_exact(profile):
    # Nominal worlds are deterministic: the episode reproduces the rehearsed batteries step for
    # step, and every planned PoI ends empty.
    env = BatchedEnv(profile, num_envs=2, seed=0, auto_reset=False)
    obs = env.reset(seeds=SEEDS[:2])
    policy = PlannerPolicy(profile)
    policy.reset(env, np.arange(2))
    batteries = [env.state.e_rem.copy()]
    while not env.done.all():
        actions = policy.act(env, obs)
        assert actions.shape == (2, profile.team.size, 2)
        norm = np.linalg.norm(actions, axis=-1)
        assert (np.isclose(norm, 1.0) | (norm == 0.0)).all()
        obs = env.step(actions).obs
        batteries.append(env.state.e_rem.copy())
    assert env.state.t.tolist() == [profile.world.max_steps] * 2          # no collision, no depletion
    predicted = np.stack([plan.battery for plan in policy.plans], 1)       # (T + 1, B, M)
    np.testing.assert_allclose(np.array(batteries), predicted, atol=1e-9)
    for b, plan in enumerate(policy.plans):
        planned = np.setdiff1d(np.flatnonzero(env.state.poi_on[b]), plan.skipped_pois)
        assert env.state.poi_data[b][planned].max() == 0.0


def test_it_does_not_replan_when_the_world_changes():
    dynamic = load_profile("paper-2m1c-dynamic")     # new PoIs at 150, an obstacle at 250, MUAV 1 lost at 400
    env = BatchedEnv(dynamic, num_envs=2, seed=0, auto_reset=False)
    obs = env.reset(seeds=SEEDS[:2])
    policy = PlannerPolicy(dynamic)
    policy.reset(env, np.arange(2))
    plans = list(policy.plans)
    before = copy.deepcopy(plans)
    routes, dwell, schedule = policy.wps.copy(), policy.dwell_plan.copy(), policy.cuav_target.copy()
    pois0, obstacles0 = env.state.poi_on.sum(1), env.state.cyl_on.sum(1)
    while env.state.t.min() < 401 and not env.done.all():
        obs = env.step(policy.act(env, obs)).obs
    assert (env.state.poi_on.sum(1) > pois0).all() and (env.state.cyl_on.sum(1) > obstacles0).all()
    assert not env.state.alive[:, 1].any()
    for b in range(2):
        assert policy.plans[b] is plans[b]
        for name in ("routes", "is_stop", "dwell", "leg_steps"):
            for new, old in zip(getattr(plans[b], name), getattr(before[b], name), strict=True):
                np.testing.assert_array_equal(new, old)
        np.testing.assert_array_equal(plans[b].cuav_target, before[b].cuav_target)
    np.testing.assert_array_equal(policy.wps, routes)
    np.testing.assert_array_equal(policy.dwell_plan, dwell)
    np.testing.assert_array_equal(policy.cuav_target, schedule)


def test_it_collects_far_more_than_random(profile):
    planner = evaluate(profile, PlannerPolicy(profile), 2, seed=SEEDS[0], trace_first=False)
    random = evaluate(profile, make_policy("random", profile), 2, seed=SEEDS[0], trace_first=False)
    assert planner.summary["C"]["mean"] >= 0.95
    assert planner.summary["C"]["mean"] >= random.summary["C"]["mean"] + 0.5
