"""The kinematic motion: full steps for saturated headings, a ramp below, hover near zero."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.dynamics.kinematic import step_fraction
from hgam_fly.env.batched import BatchedEnv


def test_step_fraction_by_hand():
    # hover_below 0.05, full 0.5: (0.275 - 0.05) / 0.45 = 0.5
    got = step_fraction(np.array([0.0, 0.04, 0.05, 0.275, 0.5, 1.2]), 0.05, 0.5)
    np.testing.assert_allclose(got, [0.0, 0.0, 0.0, 0.5, 1.0, 1.0])


@pytest.mark.parametrize("action, distance", [((1.0, 0.0), 0.13), ((0.6, 0.8), 0.13), ((0.275, 0.0), 0.065),
                                              ((0.0, 0.0), 0.0), ((0.03, 0.03), 0.0), ((-1.0, -1.0), 0.13)])
def test_distance_flown_per_step(profile, action, distance):
    env = BatchedEnv(profile, num_envs=1, auto_reset=False)
    env.reset(seeds=[0])
    env.state.pos[0, 0] = (8.0, 8.0)
    actions = np.zeros((1, 3, 2))
    actions[0, 0] = action
    before = env.state.pos[0, 0].copy()
    result = env.step(actions)
    moved = np.linalg.norm(env.state.pos[0, 0] - before)
    assert moved == pytest.approx(distance, abs=1e-12)
    assert result.info["moved"][0, 0] == pytest.approx(distance, abs=1e-12)
    if distance > 0:   # along the action's direction
        unit = np.asarray(action) / np.linalg.norm(action)
        np.testing.assert_allclose((env.state.pos[0, 0] - before) / distance, unit, atol=1e-12)
