"""planner-replan: the planner made again at every event from the world's state (new PoIs, an
obstacle, a lost UAV), for the team still flying; the new CUAV schedule starts at that step."""

from __future__ import annotations

import numpy as np

from hgam_fly.baselines.planner.replan import ReplanningPlanner
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.evaluation.runner import evaluate
from hgam_fly.profile import load_profile
from hgam_fly.registry import make_policy

SEEDS = [100000, 100001]


def test_it_replans_at_every_event_and_the_lost_muav_gets_no_route_and_no_charger():
    dynamic = load_profile("paper-2m1c-dynamic")     # new PoIs at 120, an obstacle at 150, MUAV 1 lost at 200
    events = [e.step for e in dynamic.events]
    env = BatchedEnv(dynamic, num_envs=2, seed=0, auto_reset=False)
    obs = env.reset(seeds=SEEDS)
    policy = ReplanningPlanner(dynamic)
    policy.reset(env, np.arange(2))
    first = policy.wps.copy()
    while env.state.t.min() < max(events) + 2 and not env.done.all():
        obs = env.step(policy.act(env, obs)).obs
    assert policy.replans == 2 * len(events)                  # each world, once per event
    assert not env.state.alive[:, 1].any()
    assert (policy.n_wp[:, 1] == 0).all()                     # the lost MUAV flies nothing
    t_lost = events[-1]
    assert (policy.cuav_target[:, 0, t_lost + 1:] != 1).all()  # and is charged by nobody from then on
    assert not np.array_equal(policy.wps[:, 0], first[:, 0])  # MUAV 0 has a new route


def test_it_collects_more_than_the_plan_that_never_changes():
    dynamic = load_profile("paper-2m1c-dynamic")
    fixed = evaluate(dynamic, make_policy("planner", dynamic), 2, seed=SEEDS[0], trace_first=False)
    replan = evaluate(dynamic, make_policy("planner-replan", dynamic), 2, seed=SEEDS[0], trace_first=False)
    assert replan.summary["C"]["mean"] >= fixed.summary["C"]["mean"] + 0.1
