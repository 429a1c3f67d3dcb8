"""Team mates' constant-velocity Kalman filters, with numbers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.agent.perception import Perception, TrackingNoise
from hgam_fly.agent.tracking import NeighbourTracker, cv_process_noise
from hgam_fly.dynamics.airframe import load_world_scale


def test_a_constant_velocity_track_is_predicted_across_a_gap():
    # x = 1 + 0.4 t, y = 2 - 0.2 t: each report lies where the last one predicts it, so the
    # filter holds the track exactly whatever its noise, and extrapolates it over the gap
    tr = NeighbourTracker(3, accel_std=0.15, pos_std=0.005, vel_std=0.005, max_predict_s=1.0)
    for t in (0.0, 0.1, 0.2):
        assert tr.update(1, t, (1 + 0.4 * t, 2 - 0.2 * t), (0.4, -0.2))
    pos, vel = tr.predict(0.7)                          # 0.5 s without a report
    np.testing.assert_allclose(pos[1], (1.28, 1.86), atol=1e-12)
    np.testing.assert_allclose(vel[1], (0.4, -0.2), atol=1e-12)
    assert tr.known.tolist() == [False, True, False] and math.isinf(tr.pos_std_now[2])
    pos, _ = tr.predict(5.0)                            # silent for 4.8 s: extrapolated 1 s at most
    np.testing.assert_allclose(pos[1], (1.48, 1.76), atol=1e-12)


def test_one_update_blends_prediction_and_report_as_worked_by_hand():
    # per axis: P0 = R = I, dt = 1, q = 6: P_pred = F P0 F' + q [[1/3, 1/2], [1/2, 1]] = [[4, 4], [4, 7]];
    # S = P_pred + I = [[5, 4], [4, 8]], det 24; K = P_pred S^-1 = [[16, 4], [4, 19]] / 24.
    # Predicted (0, 0), reported (position 1, velocity 0): x = K (1, 0) = (2/3, 1/6); P = K R = K.
    tr = NeighbourTracker(2, accel_std=math.sqrt(6.0), pos_std=1.0, vel_std=1.0)
    tr.update(1, 0.0, (0.0, 0.0), (0.0, 0.0))
    tr.update(1, 1.0, (1.0, 0.0), (0.0, 0.0))
    kf = tr.filters[1]
    np.testing.assert_allclose(kf.x[:, 0], (2 / 3, 0.0, 1 / 6, 0.0), atol=1e-12)
    np.testing.assert_allclose(kf.P[np.ix_([0, 2], [0, 2])], np.array([[16, 4], [4, 19]]) / 24, atol=1e-12)
    np.testing.assert_allclose(cv_process_noise(1.0, math.sqrt(6.0))[np.ix_([0, 2], [0, 2])], [[2, 3], [3, 6]])


def test_the_prediction_grows_less_certain_with_the_gap():
    # one report, P = diag(0.1^2, 0.05^2) per axis; 0.5 s later with accel_std 0.2:
    # var = 0.1^2 + 0.5^2 * 0.05^2 + 0.2^2 * 0.5^3 / 3
    tr = NeighbourTracker(2, accel_std=0.2, pos_std=0.1, vel_std=0.05, max_predict_s=2.0)
    tr.update(1, 3.0, (5.0, 5.0), (0.0, 0.0))
    tr.predict(3.5)
    assert tr.pos_std_now[1] == pytest.approx(math.sqrt(0.01 + 0.25 * 0.0025 + 0.04 * 0.125 / 3), rel=1e-12)
    stds = []
    for now in (3.0, 3.2, 3.6, 4.5):
        tr.predict(now)
        stds.append(tr.pos_std_now[1])
    assert stds[0] == pytest.approx(0.1) and (np.diff(stds) > 0).all()


def test_a_late_or_repeated_report_is_dropped_and_counted():
    tr = NeighbourTracker(2, accel_std=0.15, pos_std=0.005, vel_std=0.005)
    assert tr.update(1, 1.0, (2.0, 0.0), (1.0, 0.0))
    x_before = tr.filters[1].x.copy()
    assert not tr.update(1, 0.8, (5.0, 5.0), (0.0, 0.0))     # sampled before the filter's state
    assert not tr.update(1, 1.0, (2.0, 0.0), (1.0, 0.0))     # the same report again
    assert not tr.update(1, 1.2, (math.nan, 0.0), (1.0, 0.0))  # not a number: nothing to fold in
    assert tr.stale == 2 and tr.time_s[1] == 1.0
    np.testing.assert_array_equal(tr.filters[1].x, x_before)
    pos, _ = tr.predict(1.5)
    np.testing.assert_allclose(pos[1], (2.5, 0.0), atol=1e-12)
    pos, _ = tr.predict(0.9)                                # before the newest report: never backwards
    np.testing.assert_allclose(pos[1], (2.0, 0.0), atol=1e-12)


class _Mate:
    """An HGAM_TEAM_STATE as pymavlink decodes it (mate 1 = system 2, a MUAV)."""

    mate_system, z, battery, energy_remaining, energy_charged, role, alive = 2, 1.5, 0.8, 80.0, 0.0, 0, 1

    def __init__(self, t_s: float, x: float, y: float, vx: float, vy: float):
        self.time_usec, self.x, self.y, self.vx, self.vy = round(t_s * 1e6), x, y, vx, vy

    def get_type(self) -> str:
        return "HGAM_TEAM_STATE"


def test_perception_predicts_a_mate_whose_reports_were_lost_and_ignores_a_late_one(profile):
    scale = load_world_scale("paper")
    per = Perception(profile, 0, scale, tracking=TrackingNoise(accel_std_m_s2=3.0))
    per.handle(_Mate(0.0, 4.0, 5.0, 0.2, 0.1))
    per.handle(_Mate(0.1, 4.02, 5.01, 0.2, 0.1))
    per.observe(now_s=0.6)                                 # reports of 0.2 .. 0.6 s lost
    np.testing.assert_allclose(per.pred_pos[1], (4.12, 5.06), atol=1e-9)
    np.testing.assert_allclose(per.pred_vel_unit_s[1], (0.2, 0.1), atol=1e-9)
    per.handle(_Mate(0.05, 9.0, 9.0, 0.0, 0.0))             # a copy overtaken by the newer one
    per.observe(now_s=0.6)
    np.testing.assert_allclose(per.pred_pos[1], (4.12, 5.06), atol=1e-9)
    assert per.tracker.stale == 1 and per.mates_pos[1].tolist() == [4.02, 5.01]


def test_the_filter_does_filterpys_arithmetic_bit_for_bit():
    # the reference implementation (a test dependency): the same reports, the same bits
    from filterpy.common import Q_continuous_white_noise
    from filterpy.kalman import KalmanFilter

    from hgam_fly.agent.tracking import CvFilter, cv_transition

    rng = np.random.default_rng(7)
    r = np.diag([0.005**2, 0.005**2, 0.01**2, 0.01**2])
    z0 = rng.normal(size=4)
    ref = KalmanFilter(dim_x=4, dim_z=4)
    ref.x, ref.P, ref.R, ref.H = z0.reshape(4, 1).copy(), r.copy(), r.copy(), np.eye(4)
    ours = CvFilter(z0, r)
    for dt in rng.uniform(0.01, 0.5, size=200):
        q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=0.15**2, block_size=2, order_by_dim=False)
        np.testing.assert_array_equal(cv_process_noise(dt, 0.15), q)
        z = rng.normal(size=(4, 1))
        ref.predict(F=cv_transition(dt), Q=q)
        ref.update(z)
        ours.predict(cv_transition(dt), cv_process_noise(dt, 0.15))
        ours.update(z)
        np.testing.assert_array_equal(ours.x, ref.x)
        np.testing.assert_array_equal(ours.P, ref.P)
