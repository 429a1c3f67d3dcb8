"""The `greedy-cover` teacher: a function of the observation, and a sensible one."""

from __future__ import annotations

import numpy as np

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import load_profile
from hgam_fly.registry import make_policy
from hgam_fly.world.observation import observation_specs


def _env(seed=7):
    profile = load_profile("paper-2m1c")
    env = BatchedEnv(profile, num_envs=4, seed=seed, auto_reset=False)
    return profile, env, env.reset(seeds=np.arange(4) + 10_000)


def test_same_observation_same_action_whatever_came_before():
    profile, env, obs = _env()
    a, b = make_policy("greedy-cover", profile), make_policy("greedy-cover", profile)
    a.reset(env, np.arange(4))
    b.reset(env, np.arange(4))
    for _ in range(30):                       # a has lived through 30 steps, b has not
        obs = env.step(a.act(env, obs)).obs
    assert np.allclose(a.act(env, obs), b.act(env, obs))


def test_exploring_muav_heads_for_the_open_cells_weighted_centroid():
    profile, env, obs = _env()
    spec = observation_specs(profile)["muav"]
    pol = make_policy("greedy-cover", profile)
    pol.reset(env, np.arange(4))
    o = obs.muav.copy()
    o[..., spec.slice("pois")] = 0.0                     # nothing in view
    o[..., spec.slice("neighbours")] = 0.0
    o[..., spec.slice("laser")] = 1.0                    # nothing near
    o[..., spec.slice("position")] = [0.5 / 16, 0.5 / 16]   # at (0.5, 0.5) units, in cell (0, 0)
    cov = np.zeros(64)
    cov[1 * 8 + 3] = 1.0                                 # only cell ix=3, iy=1 (centre (7, 3)) is open
    o[..., spec.slice("coverage")] = cov
    heading = pol._muav(o, obs.graph[:, :2])
    expected = np.array([6.5, 2.5]) / np.hypot(6.5, 2.5)
    assert np.allclose(heading, expected, atol=1e-9)
    # two open cells, centres (7, 3) at distance 6.96 and (1, 5) at distance 4.53 (offset (0.5, 4.5)):
    # weights (1 + d)^-3 = 1.98e-3 and 6.20e-3, so the goal leans to the nearer one
    cov[2 * 8 + 0] = 1.0
    o[..., spec.slice("coverage")] = cov
    d1, d2 = np.hypot(6.5, 2.5), np.hypot(0.5, 4.5)
    w1, w2 = (1 + d1) ** -3, (1 + d2) ** -3
    goal = (w1 * np.array([6.5, 2.5]) + w2 * np.array([0.5, 4.5])) / (w1 + w2)
    assert np.allclose(pol._muav(o, obs.graph[:, :2]), goal / np.linalg.norm(goal), atol=1e-9)


def test_the_cuav_leaves_a_half_full_muav_for_a_stranded_one_only_with_a_rescue_threshold():
    from hgam_fly.baselines.cover import CoverPolicy
    from hgam_fly.world.observation import N_TEAM

    profile, _, obs = _env()
    spec = observation_specs(profile)["cuav"]
    diag = np.hypot(*profile.world.size[:2])
    o = obs.cuav.copy()
    o[..., spec.slice("laser")] = 1.0                    # nothing near
    team = np.zeros((2, N_TEAM))
    team[0] = (0.45, 0.0, 0.5 / diag, 0.0, 0.5 / diag, 1.0)      # MUAV 0: in charging range, 45% full
    team[1] = (0.18, 0.0, 0.0, -6.0 / diag, 6.0 / diag, 1.0)     # MUAV 1: 6 units south, 18% left
    o[..., spec.slice("team")] = team.ravel()
    graph = obs.graph[:, 2:]
    stay = CoverPolicy(profile)._cuav(o, graph)                          # the rule of the tables: keep charging MUAV 0,
    rescue = CoverPolicy(profile, rescue_battery=0.25)._cuav(o, graph)  # hovering by it; below 25% and out of range:
    assert np.allclose(stay, 0.0, atol=1e-9)                      # MUAV 1 first, straight south
    assert np.allclose(rescue, [0.0, -1.0], atol=1e-9)
