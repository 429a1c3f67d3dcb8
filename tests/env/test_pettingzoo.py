"""The PettingZoo parallel env: the API test, agents and spaces, whole-episode determinism, events."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
pytest.importorskip("gymnasium")

from gymnasium import spaces
from pettingzoo.test import parallel_api_test

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.env.pettingzoo_env import HgamParallelEnv, make_parallel_env
from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import load_profile
from hgam_fly.world.geometry import beam_directions
from hgam_fly.world.layout import training_episode_seed
from hgam_fly.world.metrics import METRICS
from hgam_fly.world.step import TERMS


def wander(env: HgamParallelEnv, observations: dict, rng: np.random.Generator) -> dict:
    """Fly each agent along its most open laser beam, a little at random (episodes of ~400 steps)."""
    dirs = beam_directions(env.profile.sensors.laser_beams)
    actions = {}
    for agent in env.agents:
        lasers = observations[agent][env.specs[agent.split("_")[0]].slice("laser")]
        smooth = lasers + 0.5 * (np.roll(lasers, 1) + np.roll(lasers, -1))
        actions[agent] = dirs[(smooth + 0.2 * rng.random(smooth.shape)).argmax()].astype(np.float32)
    return actions


def hover(env: HgamParallelEnv) -> dict:
    return {agent: np.zeros(2, np.float32) for agent in env.agents}


def test_parallel_api_test_passes() -> None:
    parallel_api_test(make_parallel_env("paper-2m1c"), num_cycles=200)


def test_agents_and_spaces() -> None:
    env = make_parallel_env("paper-2m1c", team="4m2c")
    assert env.possible_agents == ["muav_0", "muav_1", "muav_2", "muav_3", "cuav_0", "cuav_1"]
    assert env.agents == []
    env.reset(seed=0)
    assert env.agents == env.possible_agents
    for agent in env.possible_agents:
        role = agent.split("_")[0]
        obs_space, act_space = env.observation_space(agent), env.action_space(agent)
        assert isinstance(obs_space, spaces.Box) and obs_space.dtype == np.float32
        assert obs_space.shape == (env.specs[role].size,)
        assert obs_space is env.observation_space(agent) and act_space is env.action_space(agent)
        assert act_space == spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space("muav_0").shape != env.observation_space("cuav_0").shape
    laser = env.specs["muav"].slice("laser")
    assert (env.observation_space("muav_0").low[laser] == 0).all()
    assert (env.observation_space("muav_0").high[laser] == 1).all()
    with pytest.raises(EnvUsageError, match="unknown agent"):
        env.observation_space("muav_9")


def test_make_parallel_env_takes_a_profile_and_overrides() -> None:
    env = make_parallel_env(load_profile("paper-2m1c"), team="3m1c", view="global")
    assert env.profile.observation.view == "global"
    assert env.possible_agents == ["muav_0", "muav_1", "muav_2", "cuav_0"]


def assert_inside_spaces(env: HgamParallelEnv, observations: dict) -> None:
    for agent, obs in observations.items():
        assert env.observation_space(agent).contains(obs), (agent, obs)


@pytest.mark.parametrize(("name", "wandering"), [("paper-2m1c", True), ("paper-2m1c-global", False)])
def test_observations_stay_inside_their_spaces(name: str, wandering: bool) -> None:
    env = make_parallel_env(name)
    rng = np.random.default_rng(0)
    for seed in (0, 1):
        observations, _ = env.reset(seed=seed)
        while env.agents:
            assert_inside_spaces(env, observations)
            actions = wander(env, observations, rng) if wandering and seed == 0 else {
                agent: env.action_space(agent).sample() for agent in env.agents}
            observations, *_ = env.step(actions)
        assert_inside_spaces(env, observations)


def run_episode(env: HgamParallelEnv, seed: int, actions: list[dict] | None = None) -> tuple[list, list]:
    """Fly one episode; ``actions`` replays a recorded sequence, else wander and record it."""
    record = actions is None
    actions = [] if actions is None else actions
    rng = np.random.default_rng(42)
    observations, _ = env.reset(seed=seed)
    trace = [observations]
    for k in range(10_000):
        if not env.agents:
            break
        if record:
            actions.append(wander(env, observations, rng))
        observations, rewards, terminations, truncations, infos = env.step(actions[k])
        trace.append((observations, rewards, terminations, truncations,
                      {agent: info["terms"] for agent, info in infos.items()}))
    return trace, actions


def test_same_seed_and_actions_give_the_same_whole_episode() -> None:
    trace_a, actions = run_episode(make_parallel_env("paper-2m1c", seed=1), seed=3)
    trace_b, _ = run_episode(make_parallel_env("paper-2m1c", seed=2), seed=3, actions=actions)
    assert len(trace_a) > 300, "the wander policy should fly a few hundred steps"
    assert len(trace_a) == len(trace_b)
    for a, b in zip(trace_a, trace_b, strict=True):
        # observations are float32 arrays and the rest plain floats/bools: == is bit equality here
        observations_a, observations_b = (a, b) if isinstance(a, dict) else (a[0], b[0])
        assert observations_a.keys() == observations_b.keys()
        for agent in observations_a:
            np.testing.assert_array_equal(observations_a[agent], observations_b[agent])
        if not isinstance(a, dict):
            assert a[1:] == b[1:]
    env = make_parallel_env("paper-2m1c", seed=1)
    other, _ = env.reset(seed=4)
    assert not np.array_equal(other["muav_0"], trace_a[0]["muav_0"])
    other, *_ = env.step(actions[0])
    assert not np.array_equal(other["cuav_0"], trace_a[1][0]["cuav_0"])


def test_reset_seeds_match_the_batched_env() -> None:
    profile = load_profile("paper-2m1c")
    env = HgamParallelEnv(profile, seed=9)
    observations, infos = env.reset(seed=7)
    batched = BatchedEnv(profile, num_envs=1).reset(seeds=[7])
    assert env.episode_seed == 7 and infos == {agent: {} for agent in env.possible_agents}
    np.testing.assert_array_equal(observations["muav_1"], batched.muav[0, 1])
    np.testing.assert_array_equal(observations["cuav_0"], batched.cuav[0, 0])
    env.reset()
    assert env.episode_seed == training_episode_seed(9, 1)  # the reset(seed=7) counted as episode 0
    with pytest.raises(EnvUsageError, match="seed"):
        env.reset(seed=-1)
    env.reset(seed=0, options={"anything": 1})


def test_infos_carry_reward_terms_and_the_ended_episode() -> None:
    env = make_parallel_env("paper-2m1c")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        live = list(env.agents)
        actions = {agent: rng.uniform(-1.0, 1.0, 2) for agent in live}
        _, rewards, terminations, truncations, infos = env.step(actions)
        assert set(rewards) == set(infos) == set(terminations) == set(truncations) == set(live)
        for agent in live:
            returns[agent] += rewards[agent]
            assert tuple(infos[agent]["terms"]) == TERMS
            assert sum(infos[agent]["terms"].values()) == pytest.approx(rewards[agent], abs=1e-9)
    ended = [info["episode"] for info in infos.values()]
    assert all(e == ended[0] | {"return": e["return"]} for e in ended)
    episode = ended[0]
    assert episode["seed"] == 0 and episode["cause"] in ("collision", "depleted", "time limit")
    assert set(episode["metrics"]) == set(METRICS)
    assert all(terminations.values()) == (episode["cause"] != "time limit")
    for agent, info in infos.items():
        assert info["episode"]["return"] == pytest.approx(returns[agent], rel=1e-9)
    with pytest.raises(EnvUsageError, match="reset"):
        env.step({})


def test_a_lost_uav_leaves_the_agents() -> None:
    env = make_parallel_env("paper-2m1c-dynamic")
    lost = next(e.step for e in env.profile.events if e.kind == "uav_lost")
    env.reset(seed=2)
    for step in range(1, 701):
        observations, rewards, terminations, truncations, infos = env.step(hover(env))
        assert_inside_spaces(env, observations)
        if step < lost:
            assert env.agents == ["muav_0", "muav_1", "cuav_0"]
        if step == lost:
            assert terminations == {"muav_0": False, "muav_1": True, "cuav_0": False}
            assert infos["muav_1"]["lost"] is True and "lost" not in infos["muav_0"]
            assert rewards["muav_1"] == 0.0
            assert env.agents == ["muav_0", "cuav_0"]
        if step > lost:
            assert set(observations) == {"muav_0", "cuav_0"}
    assert truncations == {"muav_0": True, "cuav_0": True}
    assert env.agents == []
    assert infos["muav_0"]["episode"]["cause"] == "time limit" and infos["muav_0"]["episode"]["length"] == 700


def test_step_usage_errors() -> None:
    env = make_parallel_env("paper-2m1c")
    with pytest.raises(EnvUsageError, match="reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(EnvUsageError, match=r"missing \['cuav_0'\]"):
        env.step({"muav_0": np.zeros(2), "muav_1": np.zeros(2)})
    with pytest.raises(EnvUsageError, match="unknown agents"):
        env.step(hover(env) | {"muav_7": np.zeros(2)})
    with pytest.raises(EnvUsageError, match=r"shape \(2,\)"):
        env.step(hover(env) | {"cuav_0": np.zeros(3)})
    with pytest.raises(EnvUsageError, match="NaN"):
        env.step(hover(env) | {"muav_1": np.array([np.nan, 0.0])})


def test_the_core_package_does_not_import_the_rl_api() -> None:
    code = ("import sys, hgam_fly, hgam_fly.env.batched, hgam_fly.profile; "
            "assert not {'gymnasium', 'pettingzoo'} & set(sys.modules), sorted(sys.modules)")
    root = Path(__file__).resolve().parents[2]
    env = os.environ | {"PYTHONPATH": os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")]))}
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60, cwd=root, env=env)
