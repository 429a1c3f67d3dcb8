"""A flying agent's greedy policy gives the batched baseline's heading for the same observation."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.agent.policy import GreedyAgentPolicy
from hgam_fly.baselines.greedy import GreedyPolicy
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import load_profile


@pytest.fixture(scope="module")
def profile():
    return load_profile("paper-2m1c")


def test_greedy_for_one_uav_equals_the_batch_policy_row(profile):
    # Observations the team meets while flying greedy; each UAV's agent policy must pick the
    # batch policy's heading for its row, given the same exploration heading.
    env = BatchedEnv(profile, num_envs=4, seed=3)
    obs = env.reset()
    batch = GreedyPolicy(profile, seed=0)
    batch.reset(env, np.arange(4))
    m = profile.team.muavs
    agents = [GreedyAgentPolicy(profile, i, seed=0) for i in range(profile.team.size)]
    checked = 0
    for _ in range(60):
        heading_before = batch.heading.copy()
        age_before = batch.age.copy()
        actions = batch.act(env, obs)
        for b in range(env.num_envs):
            for i, agent in enumerate(agents):
                if i < m:
                    # the agent keeps its own exploration state: give it the batch's for this row
                    agent.policy.heading[0, 0] = heading_before[b, i]
                    agent.policy.age[0, 0] = age_before[b, i]
                    row = obs.muav[b, i]
                else:
                    row = obs.cuav[b, i - m]
                got = agent.act(row, obs.graph[b, i], obs.graph_mask[b, i])
                renewed = i < m and agent.policy.age[0, 0] == 1 and age_before[b, i] != 0
                if not renewed:      # a renewed heading is a fresh random draw: streams differ
                    np.testing.assert_allclose(got, actions[b, i], atol=1e-12)
                    checked += 1
        obs = env.step(actions).obs
    assert checked > 0.9 * 60 * env.num_envs * profile.team.size


def test_the_agents_command_velocity_is_the_worlds_heading_rule(profile):
    from hgam_fly.agent.agent import command_velocity
    from hgam_fly.dynamics.kinematic import headings

    u = profile.uav
    rng = np.random.default_rng(0)
    actions = np.concatenate([rng.uniform(-1.5, 1.5, (2000, 2)), rng.uniform(-0.1, 0.1, (500, 2)),
                              [[0.0, 0.0], [u.hover_below_norm, 0.0], [0.0, u.full_step_norm], [2.0, -3.0]]])
    unit, frac = headings(actions, profile)
    expected = unit * (frac * 5.2)[:, None]
    got = np.array([command_velocity(ax, ay, u.hover_below_norm, u.full_step_norm, 5.2) for ax, ay in actions])
    np.testing.assert_array_equal(got, expected)


def test_greedy_cover_for_one_uav_equals_the_batch_policy_row(profile):
    from hgam_fly.baselines.cover import CoverPolicy

    env = BatchedEnv(profile, num_envs=2, seed=4)
    obs = env.reset()
    batch = CoverPolicy(profile)
    batch.reset(env, np.arange(2))
    agents = [GreedyAgentPolicy(profile, i, cover=True) for i in range(profile.team.size)]
    assert agents[0].name == "greedy-cover"
    m = profile.team.muavs
    for _ in range(40):
        actions = batch.act(env, obs)
        for b in range(env.num_envs):
            for i, agent in enumerate(agents):
                row = obs.muav[b, i] if i < m else obs.cuav[b, i - m]
                open_cells = i >= m or (row[observation_slice(profile, "coverage")] > 0.5).any()
                if open_cells:      # stateless while some coverage cell is open
                    np.testing.assert_allclose(agent.act(row, obs.graph[b, i], obs.graph_mask[b, i]),
                                               actions[b, i], atol=1e-12)
        obs = env.step(actions).obs


def observation_slice(profile, name):
    from hgam_fly.world.observation import observation_specs

    return observation_specs(profile)["muav"].slice(name)


def test_an_agents_actor_flies_the_rendezvous_as_the_batched_policy_does():
    # the generalist on the blackout world while the link is down: each UAV's agent policy, given
    # its row of the env's observation and the same team-link row, picks the batched policy's heading
    from hgam_fly.agent.policy import ExportedActorPolicy
    from hgam_fly.resources import resource_dir
    from hgam_fly.runtime.actors import ActorPolicy

    prof = load_profile("paper-2m1c-blackout", layout="set")
    folder = resource_dir("policies") / "generalist-hgam"
    env = BatchedEnv(prof, num_envs=8, seed=0, auto_reset=False)
    obs = env.reset(seeds=np.arange(8) + 10_000)
    batch = ActorPolicy(folder, prof)
    for _ in range(102):                                   # the link drops at step 100, silent from t = 102
        if env.state.t[0] == 101:
            env.state.e_rem[:, 0] = 20.0                   # MUAV 0 at 20%: it flies to the CUAV
        obs = env.step(batch.act(env, obs)).obs
    assert obs.link[:, :, 0].all()
    want = batch.act(env, obs)

    class _Link:                                           # a perception that knows only its link row
        def __init__(self, row):
            self.row = row

        def team_link(self):
            return self.row

    m = prof.team.muavs
    for i in range(prof.team.size):
        agent = ExportedActorPolicy(folder, prof, i)
        for b in range(8):
            agent.bind(_Link(obs.link[b, i]))
            rows = obs.muav[b, i] if i < m else obs.cuav[b, i - m]
            got = agent.act(rows, obs.graph[b, i], obs.graph_mask[b, i])
            np.testing.assert_allclose(got, want[b, i], atol=1e-5)
    # the CUAVs keep station (towards where they were, 2 steps back) and MUAV 0 heads for the CUAV
    for j in (m, 0):
        to = obs.link[:, j, 1:]
        far = np.linalg.norm(to, axis=1) > 0.2 + (0.0 if j == m else 1.1)
        assert far.sum() >= 4
        cos = (want[far, j] * to[far]).sum(1) / np.linalg.norm(want[far, j], axis=1) / np.linalg.norm(to[far], axis=1)
        assert np.all(cos > 0.5)
