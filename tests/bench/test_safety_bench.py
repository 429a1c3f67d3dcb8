"""The safety benchmark's property, small: random flyers collide without the filter, never with it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from hgam_fly.bench.safety_bench import format_safety_bench, run_safety_bench, velocity_to_action
from hgam_fly.dynamics.kinematic import headings
from hgam_fly.profile import load_profile


@pytest.mark.parametrize("motion", ["kinematic", "multirotor"])
def test_random_flyers_collide_without_the_safety_layer_and_never_with_it(motion):
    result = run_safety_bench(episodes=6, motion=motion, batch=6, hold_steps=20)
    assert result["off"]["collision_episodes"] >= 5         # straight random flights hit something fast
    assert result["on"]["collision_episodes"] == 0
    assert result["on"]["decisions"] > 0 and 0 < result["on"]["intervention_rate"] <= 1
    assert "safety on:  0 of 6" in format_safety_bench(result)


def test_velocity_to_action_flies_the_velocity_for_one_step():
    p = load_profile("paper-2m1c")
    u = p.uav
    for v in ([3.0, -1.0], [0.0, 5.2], [0.1, 0.0], [8.0, 0.0], [0.0, 0.0]):
        a = velocity_to_action(np.array(v), 5.2, u.hover_below_norm, u.full_step_norm)
        unit, frac = headings(a, p)
        np.testing.assert_allclose(unit * frac * 5.2, np.array(v) * min(1.0, 5.2 / max(np.hypot(*v), 1e-12)),
                                   atol=1e-12)
