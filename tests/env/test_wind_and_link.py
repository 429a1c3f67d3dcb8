"""Wind and team-link dropout events, against cases worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import ProfileError
from hgam_fly.profile import _revalidate, load_profile
from hgam_fly.world.observation import NODE_FEATURES

F = {name: i for i, name in enumerate(NODE_FEATURES)}


def _with_events(events, layout="set", team=None):
    base = load_profile("paper-2m1c", team=team, layout=layout)
    return _revalidate(base, {"events": tuple(events)})


def test_a_steady_wind_drifts_a_hovering_team_by_its_speed_each_step():
    # 0.05 units per step towards 90 degrees (north, +y) from step 3 for 4 steps (steps 3..6)
    profile = _with_events([{"kind": "wind", "step": 3, "speed": 0.05, "direction_deg": 90.0, "duration": 4}])
    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    env.reset(seeds=[10_000])
    start = env.state.pos.copy()
    hover = np.zeros((1, 3, 2))
    ys = []
    for _ in range(9):
        env.step(hover)
        ys.append(env.state.pos[0, :, 1] - start[0, :, 1])
    ys = np.array(ys)                                   # (9 steps, 3 UAVs)
    np.testing.assert_allclose(ys[:2], 0.0, atol=1e-12)            # steps 1, 2: calm
    np.testing.assert_allclose(ys[2:6], np.repeat(0.05 * np.arange(1, 5)[:, None], 3, 1), atol=1e-12)  # 3..6
    np.testing.assert_allclose(ys[6:], 0.2, atol=1e-12)            # blown 4 steps, then calm again
    np.testing.assert_allclose(env.state.pos[0, :, 0], start[0, :, 0], atol=1e-12)     # nothing east-west
    # the drift costs no energy: hovering MUAVs spend what hovering costs, wind or not
    calm = BatchedEnv(_with_events([]), num_envs=1, seed=0, auto_reset=False)
    calm.reset(seeds=[10_000])
    for _ in range(9):
        calm.step(hover)
    np.testing.assert_allclose(env.state.e_rem, calm.state.e_rem)


def test_gusts_wander_around_the_mean_with_the_stated_spread():
    profile = _with_events([{"kind": "wind", "step": 1, "speed": 0.0, "gust": 0.02, "gust_steps": 5.0,
                             "direction_deg": 0.0}])
    env = BatchedEnv(profile, num_envs=64, seed=0, auto_reset=False)
    env.reset(seeds=np.arange(64) + 10_000)
    gusts = []
    for _ in range(60):
        env.step(np.zeros((64, 3, 2)))
        gusts.append(env._gust.copy())
    g = np.array(gusts[20:])                  # past the start-up transient (4 correlation times)
    assert abs(g.mean()) < 0.003
    assert g.std() == pytest.approx(0.02, rel=0.2)


def test_a_link_dropout_freezes_the_mates_where_they_were():
    # every UAV flies east at full speed (0.13 per step); the link drops at step 5 for 3 steps
    profile = _with_events([{"kind": "link_dropout", "step": 5, "duration": 3}], team="2m1c")
    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    obs = env.reset(seeds=[10_000])
    east = np.zeros((1, 3, 2))
    east[..., 0] = 1.0
    cuav_far = []
    for _ in range(10):
        obs = env.step(east).obs
        # the CUAV knows MUAV 0's offset over the link: constant while all fly east together, but
        # while the link is down the CUAV moves on and MUAV 0 stays where it was (offset shrinks)
        nodes, mask = obs.graph[0, 2], obs.graph_mask[0, 2]
        cuav_far.append(nodes[mask][:, F["dx"]].copy())
    diag = 16.0 * math.sqrt(2.0)
    dx = np.array([np.sort(v) for v in cuav_far]) * diag     # (10 steps, 2 MUAVs) units
    step = profile.uav.step_length
    # steps 1..4: the link is up, every offset stays as at the start
    np.testing.assert_allclose(dx[1:4], np.repeat(dx[:1], 3, 0), atol=1e-4)
    # steps 5, 6, 7 (t = 5..7 < 8): frozen at step 4's positions while the CUAV flies on
    for k, t in enumerate((5, 6, 7)):
        np.testing.assert_allclose(dx[t - 1], dx[0] - step * (k + 1), atol=1e-4)
    # step 8 on: live again
    np.testing.assert_allclose(dx[8:], np.repeat(dx[:1], 2, 0), atol=1e-4)


def test_event_fields_are_validated():
    with pytest.raises(ProfileError, match="duration"):
        _with_events([{"kind": "link_dropout", "step": 5}])
    with pytest.raises(ProfileError, match="speed"):
        _with_events([{"kind": "wind", "step": 5, "speed": -1.0}])


def test_the_observation_tells_each_uav_its_rendezvous_point_while_the_link_is_down():
    # all fly east at 0.13 a step; the link drops at step 5 for 6 steps (stale at t = 5..10). A
    # mate was last heard at t = 4, so each UAV counts the link silent from t = 4 + 3 = 7
    profile = _with_events([{"kind": "link_dropout", "step": 5, "duration": 6}], team="2m1c")
    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    obs = env.reset(seeds=[10_000])
    assert obs.link.shape == (1, 3, 3) and not obs.link.any()
    east = np.zeros((1, 3, 2))
    east[..., 0] = 1.0
    links, pos = [], []
    for _ in range(12):
        obs = env.step(east).obs
        links.append(obs.link[0].copy())
        pos.append(env.state.pos[0].copy())
    links, pos = np.array(links), np.array(pos)            # (12 steps, 3 UAVs, 3), (12, 3, 2); row t - 1
    flagged = [t for t in range(1, 13) if links[t - 1, :, 0].all()]
    assert flagged == [7, 8, 9, 10]
    assert not links[[t - 1 for t in range(1, 13) if t not in flagged]].any()
    step = profile.uav.step_length
    at_drop = pos[3]                                      # where every UAV was when the link dropped (t = 4)
    for t in flagged:
        # the CUAV: back to where it was, t - 4 steps west
        np.testing.assert_allclose(links[t - 1, 2, 1:], [-step * (t - 4), 0.0], atol=1e-9)
        # each MUAV: to the CUAV as the link last placed it
        for j in (0, 1):
            np.testing.assert_allclose(links[t - 1, j, 1:], at_drop[2] - pos[t - 1, j], atol=1e-9)


def test_the_rendezvous_is_the_cuav_the_link_last_told_of():
    # 2m2c: the link drops at step 2 for 8 steps (silent t = 4..9); cuav_0 is lost at step 6, which
    # nobody can know: each MUAV keeps the nearest CUAV of those alive at the drop
    profile = _with_events([{"kind": "link_dropout", "step": 2, "duration": 8},
                            {"kind": "uav_lost", "step": 6, "uav": "cuav_0"}], team="2m2c")
    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    env.reset(seeds=[10_000])
    rows = []
    for _ in range(9):
        obs = env.step(np.zeros((1, 4, 2))).obs            # hovering: nobody moves
        rows.append(obs.link[0].copy())
    stale = env.state.stale_pos[0]
    pos = env.state.pos[0]
    for t in range(4, 10):
        for j in (0, 1):
            d = stale[2:] - pos[j]
            np.testing.assert_allclose(rows[t - 1][j], [1.0, *d[np.argmin(np.linalg.norm(d, axis=1))]], atol=1e-12)
    # with no CUAV alive at the drop a MUAV has no rendezvous: the actors fly on
    profile = _with_events([{"kind": "link_dropout", "step": 2, "duration": 5},
                            {"kind": "uav_lost", "step": 1, "uav": "cuav_0"}], team="2m1c")
    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    env.reset(seeds=[10_000])
    for _ in range(5):
        obs = env.step(np.zeros((1, 3, 2))).obs
    np.testing.assert_array_equal(obs.link[0, :2], 0.0)
