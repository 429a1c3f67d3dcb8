"""The family env: missions drawn per group, padded to the largest team, absent UAVs never alive."""

from __future__ import annotations

import numpy as np

from hgam_fly.env.family import FamilyEnv, FamilyPolicy
from hgam_fly.family import load_family
from hgam_fly.registry import make_policy


def _run(steps, seed=0):
    family = load_family("generalist")
    env = FamilyEnv(family, num_envs=6, seed=seed, groups=3)
    obs = env.reset()
    pol = FamilyPolicy(lambda p: make_policy("greedy-cover", p))
    pol.reset(env, np.arange(6))
    seen = []
    for _ in range(steps):
        teams = [(g.env.n_muav, g.env.n_cuav) for g in env.groups]
        res = env.step(pol.act(env, obs))
        seen.append((teams, obs, res, [g.missions for g in env.groups]))
        obs = res.obs
        if res.final_envs is not None:
            pol.reset(env, res.final_envs)
    return env, seen


def test_absent_uavs_are_never_alive_and_earn_nothing():
    env, seen = _run(120)
    for teams, obs, res, _ in seen:
        for g, (m, c) in zip(env.groups, teams, strict=True):
            rows = g.rows
            assert not obs.alive[rows, m : env.n_muav].any() and not obs.alive[rows, env.n_muav + c :].any()
            assert (res.reward[rows, m : env.n_muav] == 0).all() and (res.reward[rows, env.n_muav + c :] == 0).all()
            assert (obs.muav[rows, m:] == 0).all() and not obs.graph_mask[rows, m : env.n_muav].any()
    assert obs.graph.shape == (6, 6, 5, obs.graph.shape[-1]) and obs.link.shape == (6, 6, 3)


def test_padding_puts_each_uavs_team_link_in_its_own_column():
    from hgam_fly.env.batched import Observation

    env = FamilyEnv(load_family("generalist"), num_envs=2, seed=0, groups=1)
    env.reset()
    m, c = 1, 1                                                    # a 1m1c world in the family's 4m2c
    link = np.array([[[1.0, 2.0, 3.0], [1.0, -0.5, 0.25]]])
    one = Observation(np.zeros((1, 1, 4), np.float32), np.zeros((1, 1, 4), np.float32),
                      np.zeros((1, 2, 1, env._node), np.float32), np.zeros((1, 2, 1), bool), np.ones((1, 2), bool),
                      link)
    padded = env._pad(one, m, c).link                              # (1, 6, 3): MUAVs 0..3, CUAVs 4..5
    np.testing.assert_array_equal(padded[0, 0], link[0, 0])
    np.testing.assert_array_equal(padded[0, env.n_muav], link[0, 1])
    assert not np.delete(padded[0], [0, env.n_muav], axis=0).any()


def test_a_group_waits_for_its_worlds_then_draws_its_next_mission():
    env, seen = _run(1500)
    ends = [(i, e) for i, (_, _, res, _) in enumerate(seen) for e in res.episodes]
    assert ends, "no episode ended in 1500 steps"
    assert max(g.missions for g in env.groups) >= 2
    waited = 0
    for i, ep in ends:
        g = env.group_of(ep.env).index
        missions = seen[i][3][g]
        if i > 0 and seen[i - 1][3][g] != missions:     # its whole group ended at once: drawn already
            continue
        for _, _, res, after in seen[i + 1 :]:
            if after[g] != missions:            # the group drew its next mission
                break
            assert not res.obs.alive[ep.env].any()    # until then the ended world counts for nothing
            waited += 1
    assert waited > 0
    assert all(0 <= e.metrics["C"] <= 1 for _, e in ends)
    assert {(e.metrics["muavs"], e.metrics["cuavs"]) for _, e in ends} <= {(m, c) for m in range(1, 5) for c in (1, 2)}


def test_the_same_seed_draws_the_same_missions():
    a, b = _run(30, seed=3)[0], _run(30, seed=3)[0]
    assert [g.env.profile.model_dump() for g in a.groups] == [g.env.profile.model_dump() for g in b.groups]
