"""Properties that hold in every world at every step, checked over random episodes.

Random headings crash within tens to a hundred steps, so a few hundred steps of a few worlds run
many whole episodes (with auto-reset), each from its own seed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import load_profile
from hgam_fly.world.geometry import clearance

N_ENVS, N_STEPS = 4, 300


def run_random(profile, seed=7, n_envs=N_ENVS, n_steps=N_STEPS, check=None):
    """Step ``n_envs`` worlds with random actions; call ``check(env, result)`` after each step.
    Returns the finished episodes."""
    env = BatchedEnv(profile, num_envs=n_envs, seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(n_steps):
        result = env.step(rng.uniform(-1.0, 1.0, (n_envs, env.n_uav, 2)))
        if check is not None:
            check(env, result)
        episodes.extend(result.episodes)
    return episodes


def check_invariants(env, result):
    s, p = env.state, env.profile
    # data: never negative, collected + remaining == initial, per world
    assert (s.poi_data >= 0.0).all()
    assert (s.poi_data <= s.poi_data0).all()
    assert (result.info["collected"] >= 0.0).all()
    np.testing.assert_allclose(s.collected.sum(1) + s.poi_data.sum(1), s.poi_data0.sum(1), atol=1e-9)
    # energy: remaining == initial + charged - consumed, per MUAV, within [0, battery_max]
    np.testing.assert_allclose(s.e_rem, s.e_init + s.e_chg - s.e_con, atol=1e-9)
    assert (s.e_rem >= 0.0).all() and (s.e_rem <= p.energy.battery_max).all()
    assert (s.e_chg >= 0.0).all() and (s.e_con >= 0.0).all()
    # every charge sent is either stored or wasted
    sent = np.where(result.info["charge_target"] >= 0, p.cuav.charge_per_step, 0.0)
    np.testing.assert_allclose(result.info["stored"] + result.info["wasted"], sent, atol=1e-12)
    assert (s.c_active <= s.t[:, None]).all()
    # the reward is the sum of its terms
    np.testing.assert_allclose(result.reward, result.terms.sum(-1), atol=1e-12)
    # observations are finite
    for arr in (result.obs.muav, result.obs.cuav, result.obs.graph):
        assert np.isfinite(arr).all()


def check_metrics(episodes, has_cuavs):
    assert len(episodes) >= 5, "the random run should finish several episodes"
    for e in episodes:
        for name, value in e.metrics.items():
            if name == "D" and not has_cuavs:
                assert math.isnan(value)
            else:
                assert 0.0 <= value <= 1.0, (name, value, e)
        assert e.cause in ("collision", "depleted", "time limit")
        assert e.terminated == (e.cause != "time limit")


def test_data_and_energy_are_conserved_and_metrics_bounded_in_random_episodes(profile):
    episodes = run_random(profile, check=check_invariants)
    check_metrics(episodes, has_cuavs=True)


def test_a_team_without_cuavs_conserves_too_and_reports_d_as_nan():
    profile = load_profile("paper-2m1c", team="2m0c")
    episodes = run_random(profile, n_steps=150, check=check_invariants)
    check_metrics(episodes, has_cuavs=False)


@pytest.mark.parametrize("name", ["paper-2m1c-global", "sparse-3m1c"])
def test_other_profiles_keep_the_invariants(name):
    episodes = run_random(load_profile(name), n_envs=2, n_steps=100, check=check_invariants)
    for e in episodes:
        for metric, value in e.metrics.items():
            assert 0.0 <= value <= 1.0, (metric, value)


def safe_random_actions(env, rng, margin=0.1):
    """Random headings, except that a UAV whose next position would come within ``margin`` of a
    collision hovers instead: episodes then run long enough to meet the scripted events."""
    s, p = env.state, env.profile
    actions = rng.uniform(-1.0, 1.0, (env.num_envs, env.n_uav, 2))
    width, height, _ = p.world.size
    for b in range(env.num_envs):
        for j in range(env.n_uav):
            a = actions[b, j]
            nxt = s.pos[b, j] + a / np.linalg.norm(a) * p.uav.step_length
            gap = clearance(nxt[0], nxt[1], s.cyl[b], s.cyl_on[b], s.box[b], s.box_on[b], width, height)
            if gap <= p.uav.radius + margin:
                actions[b, j] = 0.0
    return actions


def test_invariants_hold_through_new_pois_a_new_obstacle_and_a_lost_muav():
    # paper-2m1c-dynamic: new PoIs appear, then a cylinder, then MUAV 1 is lost
    profile = load_profile("paper-2m1c-dynamic")
    ev = {e.kind: e for e in profile.events}
    t_pois, n_new, t_cyl, t_lost = ev["new_pois"].step, ev["new_pois"].count, ev["obstacle"].step, ev["uav_lost"].step
    env = BatchedEnv(profile, num_envs=2, seed=1)
    env.reset()
    rng = np.random.default_rng(1)
    seen_lost = False
    for _ in range(450):
        result = env.step(safe_random_actions(env, rng))
        check_invariants(env, result)
        s = env.state
        for b in range(env.num_envs):
            t = s.t[b]
            assert s.poi_on[b].sum() == (100 + n_new if t >= t_pois else 100)
            assert s.cyl_on[b].sum() == (4 if t >= t_cyl else 3)
            assert s.alive[b, 1] == (t < t_lost)
            if t >= t_lost:
                seen_lost = True
                # a lost MUAV neither collects nor gets charged
                assert result.info["collected"][b, 1] == 0.0
                assert (result.info["charge_target"][b] != 1).all()
        assert not any(e.cause == "collision" for e in result.episodes)
    assert seen_lost, "no episode reached the step at which MUAV 1 is lost"
