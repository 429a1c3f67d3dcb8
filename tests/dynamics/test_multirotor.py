"""The multirotor dynamics kernel, and the ``multirotor`` motion model of the batched env."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.dynamics.airframe import load_airframe
from hgam_fly.dynamics.motion import make_motion
from hgam_fly.dynamics.multirotor import MultirotorBodies, MultirotorMotion, body_params, layer_altitudes
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import EnvUsageError

AF = load_airframe("sih-quad")
H = 1.0 / AF.simulation.physics_hz


def hovering(n: int = 1) -> MultirotorBodies:
    b = MultirotorBodies(AF, n)
    b.pos[:] = [0.0, 0.0, -10.0]
    b.pos_sp[:] = b.pos
    b.vel_sp[:] = np.nan
    b.trim_hover(np.arange(n))
    return b


def test_trimmed_hover_is_an_equilibrium():
    b = hovering()
    b.advance(np.array([0]), 30 * AF.simulation.physics_hz, H)            # 30 s
    np.testing.assert_allclose(b.pos[0], [0.0, 0.0, -10.0], atol=1e-9)
    np.testing.assert_allclose(b.vel[0], 0.0, atol=1e-9)
    assert b.thrust[0] * AF.thrust_max_n == pytest.approx(AF.weight_n, rel=1e-9)


def test_free_fall_follows_gravity_and_linear_drag():
    b = hovering()
    b.motors_on[:] = False
    b.thrust[:] = 0.0                                      # motors stopped, no spin-down
    t = 1.0
    b.advance(np.array([0]), round(t / H), H)
    k = AF.body.linear_drag_n_per_m_s / AF.body.mass_kg    # 1/s
    g = AF.simulation.gravity_m_s2
    v = g / k * (1 - math.exp(-k * t))                     # 6.20 m/s down
    z = g / k * (t - (1 - math.exp(-k * t)) / k)           # 3.61 m
    # semi-implicit Euler at 250 Hz is first order: errors of the order of k h / 2 = 0.2%
    assert b.vel[0, 2] == pytest.approx(v, rel=3e-3)
    assert b.pos[0, 2] + 10.0 == pytest.approx(z, rel=5e-3)


def test_the_ground_carries_a_vehicle_and_stops_a_fall():
    b = hovering()
    b.motors_on[:] = False
    b.advance(np.array([0]), 5 * AF.simulation.physics_hz, H)
    assert b.pos[0, 2] == 0.0 and not b.vel[0].any() and b.ground_s[0] > 2.0
    assert b.att[0, 0] == 0.0 and b.att[0, 1] == 0.0


def test_tilt_limit_and_top_speed_follow_from_thrust_and_drag():
    b = hovering()
    b.vel_sp[:] = [20.0, 0.0, np.nan]                     # more than the airframe can fly
    b.pos_sp[:, :2] = np.nan
    b.advance(np.array([0]), 20 * AF.simulation.physics_hz, H)
    tilt = math.degrees(math.acos(math.cos(b.att[0, 0]) * math.cos(b.att[0, 1])))
    assert tilt == pytest.approx(AF.autopilot.MPC_TILTMAX_AIR, abs=0.5)
    # at 45 deg with the weight carried, the horizontal force is m g: top speed m g / c = 9.8 m/s
    assert b.vel[0, 0] == pytest.approx(AF.weight_n / AF.body.linear_drag_n_per_m_s, rel=0.02)
    assert abs(b.pos[0, 2] + 10.0) < 0.2


def test_rotor_authority_bounds_the_angular_acceleration():
    bp = body_params(AF)
    # 4 rotors x 2.5 N spare x 0.2 m / sqrt 2 lever = 1.41 N m over 0.025 kg m^2
    assert bp.ang_acc_max_roll == pytest.approx(4 * 2.5 * 0.2 / math.sqrt(2) / 0.025)
    assert bp.ang_acc_max_yaw == pytest.approx(4 * 0.05 / 0.03)


# --- the batched env's motion model -------------------------------------------------------------
def test_make_motion_knows_the_multirotor(profile):
    assert isinstance(make_motion("multirotor", profile), MultirotorMotion)
    with pytest.raises(EnvUsageError, match=r"'kinematic'.*'multirotor'"):
        make_motion("helicopter", profile)


def test_layers_match_the_env(profile):
    env = BatchedEnv(profile, num_envs=1, motion="kinematic")
    np.testing.assert_allclose(layer_altitudes(profile), env.altitudes)


def _env(profile, n: int = 2) -> BatchedEnv:
    env = BatchedEnv(profile, num_envs=n, seed=0, motion="multirotor", auto_reset=False)
    env.reset(seeds=list(range(n)))
    env.state.cyl_on[:] = False
    env.state.box_on[:] = False
    return env


def test_straight_flight_reaches_the_profile_speed_and_reports_the_path(profile):
    env = _env(profile)
    start = env.state.pos[0].copy()
    actions = np.zeros((2, 3, 2))
    actions[..., 0] = 1.0                                 # east
    moved = [env.step(actions).info["moved"][0, 0] for _ in range(12)]
    assert moved[0] < 0.05                                # it has to accelerate first (3 m/s^2)
    assert moved[-1] == pytest.approx(profile.uav.step_length, rel=0.01)
    flown = env.state.pos[0] - start
    assert np.abs(flown[:, 1]).max() < 1e-6               # straight east
    np.testing.assert_allclose(flown[:, 0], sum(moved), rtol=1e-6)   # straight: path = displacement
    np.testing.assert_allclose(env.state.vel[0, :, 0], moved[-1], rtol=1e-6)


def test_uavs_keep_their_altitude_layers_under_random_actions(profile):
    env = _env(profile)
    motion = env.motion
    rng = np.random.default_rng(1)
    for _ in range(40):
        env.step(rng.uniform(-1, 1, (2, 3, 2)))
    layers = np.tile(motion.layers_m, 2)
    assert np.abs(-motion.bodies.pos[:, 2] - layers).max() < 0.5     # metres, on 20-50 m layers


def test_a_hover_action_brakes_to_a_stop(profile):
    env = _env(profile, 1)
    go = np.zeros((1, 3, 2))
    go[..., 1] = 1.0
    for _ in range(8):
        env.step(go)
    moved = [env.step(np.zeros((1, 3, 2))).info["moved"][0, 0] for _ in range(10)]
    assert moved[0] > moved[2] > 0 and moved[-1] < 1e-3
    # braking from 5.2 m/s at 3 m/s^2: 4.5 m = 0.23 units, plus the loop's lag
    assert 0.2 < sum(moved) < 0.4


def test_lost_uavs_do_not_move_and_resets_start_afresh(profile):
    env = _env(profile, 1)
    env.state.alive[0, 2] = False
    before = env.state.pos[0, 2].copy()
    res = env.step(np.ones((1, 3, 2)))
    assert res.info["moved"][0, 2] == 0.0 and (env.state.pos[0, 2] == before).all()
    env.reset(seeds=[5])
    start = env.state.pos[0].copy()
    env.step(np.zeros((1, 3, 2)))                         # a fresh episode: trimmed hover at the start
    np.testing.assert_allclose(env.state.pos[0], start, atol=1e-9)
    # someone placing a UAV by hand (as tests do) restarts it there
    env.state.pos[0, 0] = [8.0, 8.0]
    env.step(np.zeros((1, 3, 2)))
    np.testing.assert_allclose(env.state.pos[0, 0], [8.0, 8.0], atol=1e-9)


def test_motion_refuses_a_speed_the_airframe_cannot_fly(profile):
    with pytest.raises(EnvUsageError, match="whole number of physics steps"):
        MultirotorMotion(profile, physics_hz=333)
