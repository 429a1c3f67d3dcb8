"""The CBF safety filter against hand-built cases, and the property that it never lets a UAV in."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("casadi")

from hgam_fly.safety import SafetyFilter, SafetyParams, SafetyState
from hgam_fly.safety.cbf import SafetyConfigError, braking_speed
from hgam_fly.world.geometry import beam_directions, cast_lasers, clearance

FAR = 4.0


def params(**kw) -> SafetyParams:
    # a_brake 0.5 per period: a gap of 0.5 n (n + 1) / 2 is stopped in from 0.5 n (n periods)
    base = dict(dt=1.0, v_max=2.0, a_max=1.0, r_safe=0.3, d_sep=0.5, gamma=0.5, n_beams=16, beam_range=FAR,
                workspace=(16.0, 16.0), a_brake=0.5)
    base.update(kw)
    return SafetyParams(**base)


def free(n: int = 16) -> np.ndarray:
    return np.full(n, FAR)


@pytest.fixture(scope="module")
def safety() -> SafetyFilter:
    return SafetyFilter(params())


def test_braking_curve_by_hand():
    # a_brake 1, dt 1: from speed n the stop covers n (n + 1) / 2; between, linear in the gap
    got = [braking_speed(h, 1.0, 1.0, 0.5) for h in (0.0, 0.5, 1.0, 2.0, 3.0, 4.5, 6.0)]
    assert got == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert braking_speed(-0.4, 1.0, 1.0, 0.5) == pytest.approx(-0.2)    # inside the margin: leave it
    # one period at the allowed speed leaves exactly the speed the next period's braking allows
    for h in np.random.default_rng(0).uniform(1.0, 50.0, 200):
        f = braking_speed(h, 1.0, 1.0, 0.5)
        assert braking_speed(h - f, 1.0, 1.0, 0.5) == pytest.approx(f - 1.0, abs=1e-9)


def test_heading_straight_at_a_wall_stops_short_of_it(safety):
    # x = 1.8: gap 1.5 to r_safe = 3 periods of braking at 0.5, so v_x >= -f(1.5) = -1.0
    v, info = safety.certify(SafetyState(np.array([1.8, 8.0]), np.array([-1.0, 0.0]), free()), np.array([-2.0, 0.0]))
    np.testing.assert_allclose(v, [-1.0, 0.0], atol=1e-6)
    assert info["intervened"] and info["change"] == pytest.approx(1.0, abs=1e-6)
    assert info["binding"] == ("wall",)
    # flying at it: -1.0 to x = 0.8 (gap 0.5: f = 0.5), -0.5 to x = 0.3 (gap 0), then 0: stopped at r_safe
    pos, vel, xs = np.array([1.8, 8.0]), np.array([-1.0, 0.0]), []
    for _ in range(20):
        vel, _ = safety.certify(SafetyState(pos, vel, free()), np.array([-2.0, 0.0]))
        pos = pos + vel
        xs.append(pos[0])
    np.testing.assert_allclose(xs[:3], [0.8, 0.3, 0.3], atol=1e-6)
    assert min(xs) >= 0.3 - 1e-6 and abs(vel[0]) < 1e-6


def test_flying_parallel_to_a_wall_is_untouched(safety):
    v, info = safety.certify(SafetyState(np.array([0.5, 8.0]), np.array([0.0, 0.4]), free()), np.array([0.0, 0.4]))
    np.testing.assert_allclose(v, [0.0, 0.4], atol=1e-12)
    assert not info["intervened"] and not info["fallback"] and not info["solved"]


def test_far_from_everything_full_speed_is_untouched(safety):
    # gap 7.7 to every wall: f = 0.5 (n + phi) with n = 5 (7.5 <= 7.7/0.5 = 15.4 < 21): 2.51 > v_max
    v, info = safety.certify(SafetyState(np.array([8.0, 8.0]), np.array([1.5, 0.0]), free()), np.array([1.8, 0.0]))
    np.testing.assert_allclose(v, [1.8, 0.0], atol=1e-12)
    assert not info["solved"]


def test_a_laser_point_ahead_limits_the_closing_speed(safety):
    ranges = free()
    ranges[0] = 1.3                                    # beam 0 looks along +x; gap 1.0 = 2 a_brake dt^2
    v, info = safety.certify(SafetyState(np.array([8.0, 8.0]), np.array([1.0, 0.0]), ranges), np.array([2.0, 0.0]))
    # u = 2 periods of braking: n = 1, phi = (2 - 1) / 2, f = 1.5 * 0.5 = 0.75
    np.testing.assert_allclose(v, [0.75, 0.0], atol=1e-6)
    assert info["binding"] == ("obstacle",)


def test_moving_away_from_an_obstacle_is_free(safety):
    ranges = free()
    ranges[0] = 0.35                                   # close, on the +x side
    v, info = safety.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), ranges), np.array([-0.4, 0.0]))
    np.testing.assert_allclose(v, [-0.4, 0.0], atol=1e-12)
    assert not info["intervened"]


def test_inside_the_margin_it_must_move_out(safety):
    ranges = free()
    ranges[0] = 0.1                                    # 0.2 inside r_safe on the +x side: v_x <= -gamma 0.2 = -0.1
    v, _ = safety.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), ranges), np.array([0.0, 0.0]))
    np.testing.assert_allclose(v, [-0.1, 0.0], atol=1e-6)


def test_speed_limit(safety):
    v, info = safety.certify(SafetyState(np.array([8.0, 8.0]), np.array([2.0, 0.0]), free()), np.array([3.0, 0.0]))
    assert np.linalg.norm(v) <= 2.0 + 1e-9 and info["binding"] == ("speed",)


def test_acceleration_limit():
    f = SafetyFilter(params(a_max=0.1, a_brake=0.05))
    v, info = f.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), free()), np.array([0.5, 0.0]))
    # +x is a vertex of the polygon (sides face 22.5 + 45 k degrees, each at a_max dt cos(pi/8)):
    # exactly a_max dt there, the most any direction gets
    assert v == pytest.approx([0.1, 0.0], abs=1e-6) and info["binding"] == ("accel",)


def test_separation_from_a_team_mate_on_the_same_layer(safety):
    # mate 1.0 to the east, standing: u = (-1, 0) points away from it; -v_x >= -0.5 (1.0 - 0.5)
    state = SafetyState(np.array([8.0, 8.0]), np.zeros(2), free(), np.array([[9.0, 8.0]]), np.zeros((1, 2)))
    v, info = safety.certify(state, np.array([0.5, 0.0]))
    np.testing.assert_allclose(v, [0.25, 0.0], atol=1e-6)
    assert info["binding"] == ("mate",)


def test_infeasible_brakes_instead_of_raising():
    f = SafetyFilter(params(a_max=0.05, a_brake=None))
    # racing at the wall at 1.5 per period from 0.6 away: no velocity within the acceleration
    # limit keeps the barrier, so the filter brakes as hard as it may
    v_prev = np.array([-1.5, 0.0])
    v, info = f.certify(SafetyState(np.array([0.6, 8.0]), v_prev, free()), np.array([-1.5, 0.0]))
    assert info["fallback"] and info["status"]
    np.testing.assert_allclose(v, [-1.45, 0.0], atol=1e-9)


def test_nan_command_is_held(safety):
    v, _ = safety.certify(SafetyState(np.array([8.0, 8.0]), np.zeros(2), free()), np.array([np.nan, 1.0]))
    np.testing.assert_allclose(v, [0.0, 0.0], atol=1e-9)


def test_a_braking_rate_the_polygon_cannot_give_is_refused():
    with pytest.raises(SafetyConfigError, match="a_brake"):
        params(a_brake=0.95)                           # > a_max cos(pi/8) = 0.924


def test_random_cases_always_satisfy_every_barrier(safety):
    rng = np.random.default_rng(0)
    p = safety.p
    for _ in range(300):
        pos = rng.uniform(0.35, 15.65, 2)
        ranges = np.where(rng.random(16) < 0.3, rng.uniform(0.31, FAR, 16), FAR)
        vel = rng.uniform(-0.3, 0.3, 2)
        cmd = rng.uniform(-2, 2, 2)
        v, info = safety.certify(SafetyState(pos, vel, ranges), cmd)
        if info["fallback"]:
            continue
        seen = ranges < FAR
        allowed = np.array([braking_speed(r - p.r_safe, p.brake, p.dt, p.gamma) for r in ranges[seen]])
        assert (safety.beams[seen] @ v <= allowed + 1e-6).all()
        assert np.linalg.norm(v) <= p.v_max + 1e-6
        assert (pos + v * p.dt > p.r_safe - 1e-6).all()


@pytest.mark.parametrize("lagged", [False, True])
def test_random_commands_never_reach_an_obstacle_or_a_wall(lagged):
    # A UAV (radius 0.2) commanded at random among a cylinder and a box, seen only through 16
    # lasers. lagged: the vehicle's velocity follows each certified velocity at a_max (a ramp
    # within the period, as PX4's velocity reference), not at once.
    f = SafetyFilter(params(v_max=0.5, a_max=0.25, a_brake=None, r_safe=0.2 + 0.13 + 0.1, workspace=(8.0, 8.0)))
    cyl, cyl_on = np.array([[3.0, 4.0, 0.8]]), np.ones(1, bool)
    box, box_on = np.array([[6.0, 2.0, 0.6, 0.5]]), np.ones(1, bool)
    dirs, ranges = beam_directions(16), np.zeros(16)
    rng = np.random.default_rng(3)
    pos, vel, cmd = np.array([1.0, 1.0]), np.zeros(2), np.zeros(2)
    worst = math.inf
    for k in range(4000):
        if k % 15 == 0:
            cmd = rng.uniform(-1, 1, 2) * 0.5 / math.sqrt(2)
        cast_lasers(pos[0], pos[1], dirs, cyl, cyl_on, box, box_on, 8.0, 8.0, FAR, ranges)
        v, _ = f.certify(SafetyState(pos, vel, ranges), cmd)
        sub = 10
        for _ in range(sub):
            if lagged:
                dv = v - vel
                step = min(1.0, 0.25 / sub / max(np.linalg.norm(dv), 1e-12))
                vel = vel + dv * step
            else:
                vel = v
            pos = pos + vel / sub
            worst = min(worst, clearance(pos[0], pos[1], cyl, cyl_on, box, box_on, 8.0, 8.0))
    assert worst > 0.2



def test_building_the_solver_prints_nothing(capsys):
    """CasADi prints qpOASES's licence banner into whatever ``sys.stdout`` is at the time (a
    console's live display holds it and shows it at the end of a run): none of it may get out."""
    SafetyFilter(params())
    assert capsys.readouterr().out == ""
