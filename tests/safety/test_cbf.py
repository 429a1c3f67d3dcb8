"""The CBF safety filter against hand-built cases, and the property that it never lets a UAV in."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from hgam_fly.safety import SafetyFilter, SafetyParams, SafetyState

FAR = 4.0


def params(**kw) -> SafetyParams:
    base = dict(dt=1.0, v_max=0.5, a_max=1.0, r_safe=0.3, d_sep=0.5, gamma=0.5, n_beams=16, beam_range=FAR,
                workspace=(16.0, 16.0))
    base.update(kw)
    return SafetyParams(**base)


def free(n: int = 16) -> np.ndarray:
    return np.full(n, FAR)


@pytest.fixture(scope="module")
def safety() -> SafetyFilter:
    return SafetyFilter(params())


def test_heading_straight_at_a_wall_stops_short_of_it(safety):
    # x = 1.0 from the wall at x = 0: v_x >= -gamma (1.0 - 0.3) / dt = -0.35
    v, info = safety.certify(SafetyState(np.array([1.0, 8.0]), np.zeros(2), free()), np.array([-0.5, 0.0]))
    np.testing.assert_allclose(v, [-0.35, 0.0], atol=1e-6)
    assert info["intervened"] and info["change"] == pytest.approx(0.15, abs=1e-6)
    # flying at it for 60 periods: the gap to r_safe halves each period and never closes
    pos, vel = np.array([1.0, 8.0]), np.zeros(2)
    for _ in range(60):
        vel, _ = safety.certify(SafetyState(pos, vel, free()), np.array([-0.5, 0.0]))
        pos = pos + vel
        assert pos[0] > 0.3 - 1e-9          # (to rounding: the gap shrinks to 0 geometrically)
    assert pos[0] == pytest.approx(0.3, abs=1e-4)


def test_flying_parallel_to_a_wall_is_untouched(safety):
    v, info = safety.certify(SafetyState(np.array([0.5, 8.0]), np.array([0.0, 0.4]), free()), np.array([0.0, 0.4]))
    np.testing.assert_allclose(v, [0.0, 0.4], atol=1e-9)
    assert not info["intervened"] and not info["fallback"]


def test_a_laser_point_ahead_limits_the_closing_speed(safety):
    ranges = free()
    ranges[0] = 0.6                                    # beam 0 looks along +x
    v, _ = safety.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), ranges), np.array([0.5, 0.0]))
    # -d_0 . v >= -0.5 (0.6 - 0.3): v_x <= 0.15
    np.testing.assert_allclose(v, [0.15, 0.0], atol=1e-6)


def test_moving_away_from_an_obstacle_is_free(safety):
    ranges = free()
    ranges[0] = 0.35                                   # close, on the +x side
    v, info = safety.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), ranges), np.array([-0.4, 0.0]))
    np.testing.assert_allclose(v, [-0.4, 0.0], atol=1e-9)
    assert not info["intervened"]


def test_speed_limit(safety):
    v, _ = safety.certify(SafetyState(np.array([8.0, 8.0]), np.array([0.5, 0.0]), free()), np.array([3.0, 0.0]))
    assert np.linalg.norm(v) <= 0.5 + 1e-9


def test_acceleration_limit():
    f = SafetyFilter(params(a_max=0.1))
    v, _ = f.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), free()), np.array([0.5, 0.0]))
    assert np.linalg.norm(v) <= 0.1 + 1e-9


def test_separation_from_a_team_mate_on_the_same_layer(safety):
    # mate 1.0 to the east, standing: u = (-1, 0) points away from it; -v_x >= -0.5 (1.0 - 0.5)
    state = SafetyState(np.array([8.0, 8.0]), np.zeros(2), free(), np.array([[9.0, 8.0]]), np.zeros((1, 2)))
    v, _ = safety.certify(state, np.array([0.5, 0.0]))
    np.testing.assert_allclose(v, [0.25, 0.0], atol=1e-6)


def test_infeasible_brakes_instead_of_raising():
    f = SafetyFilter(params(a_max=0.05, v_max=2.0))
    # racing at the wall at 1.5 per period from 0.6 away: no velocity within the acceleration
    # limit keeps the barrier, so the filter brakes as hard as it may
    v_prev = np.array([-1.5, 0.0])
    v, info = f.certify(SafetyState(np.array([0.6, 8.0]), v_prev, free()), np.array([-1.5, 0.0]))
    assert info["fallback"]
    np.testing.assert_allclose(v, [-1.45, 0.0], atol=1e-9)


def test_nan_command_is_held(safety):
    v, _ = safety.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), free()), np.array([np.nan, 1.0]))
    np.testing.assert_allclose(v, [0.0, 0.0], atol=1e-9)


def test_random_cases_always_satisfy_every_barrier(safety):
    rng = np.random.default_rng(0)
    p = safety.p
    for _ in range(300):
        pos = rng.uniform(0.35, 15.65, 2)
        ranges = np.where(rng.random(16) < 0.3, rng.uniform(0.31, FAR, 16), FAR)
        vel = rng.uniform(-0.3, 0.3, 2)
        cmd = rng.uniform(-1, 1, 2)
        v, info = safety.certify(SafetyState(pos, vel, ranges), cmd)
        if info["fallback"]:
            continue
        seen = ranges < FAR
        assert (-(safety.beams[seen] @ v) >= -p.gamma * (ranges[seen] - p.r_safe) / p.dt - 1e-6).all()
        assert np.linalg.norm(v) <= p.v_max + 1e-6
        new = pos + v * p.dt
        assert (new > p.r_safe - 1e-6).all() or (pos <= p.r_safe).any()
