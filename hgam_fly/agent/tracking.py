"""Team mates tracked with constant-velocity Kalman filters, so late or lost relay messages are
predicted to "now".

    tracker = NeighbourTracker(n_uav=3, accel_std=0.15, pos_std=0.005, vel_std=0.005, max_predict_s=1.0)
    tracker.update(j=1, t_s=12.3, pos=(4.0, 5.0), vel=(0.2, 0.0))    # an HGAM_TEAM_STATE arrived
    pos, vel = tracker.predict(now_s=12.8)                            # (U, 2) each, at 12.8 s

One :class:`CvFilter` per team mate, state ``[x, y, vx, vy]`` in the mission frame (x east,
y north; mission units and units per second), the time of its newest report beside it. A report
(``HGAM_TEAM_STATE``: the mate's own position and velocity estimate, sampled at ``t_s`` on the
team's clock) is the measurement, ``H = I``:

- the first report of a mate starts its filter at the report (covariance ``R``);
- a newer report: predict across the gap ``dt`` with ``F = [[I, dt I], [0, I]]`` and the
  continuous white-noise-acceleration ``Q`` (spectral density ``accel_std^2`` per second: over
  one second a mate's velocity wanders by ``accel_std``), then update. The continuous model's
  ``Q`` has full rank; the piecewise-constant one (``Q_discrete_white_noise``) has rank one per
  axis, under which a report whose velocity jumped is half distrusted even when reports are
  exact;
- a report no newer than the filter's (a late copy overtaken by a newer one, or a duplicate)
  is counted in ``stale`` and dropped: the filter already holds a later state, and folding an
  older one in as if it were new would pull the estimate back along the track.

:meth:`predict` never changes a filter: it extrapolates each mate from its newest state by
``min(now - t, max_predict_s)`` (never backwards; a mate silent for longer stays where the cap
puts it rather than drifting off on an old velocity) and reports the position standard
deviation of that prediction, which grows with the gap.
"""

from __future__ import annotations

import math

import numpy as np


class CvFilter:
    """A Kalman filter with a 4-state ``x`` (4, 1), covariance ``P`` (4, 4), reports of the whole
    state (``H = I``) with noise ``R`` (4, 4). The arithmetic is :class:`filterpy.kalman.KalmanFilter`'s
    less its products with ``H = I``, which are exact (a test compares the two bit for bit), and
    without its bookkeeping: a report arrives every control period from every mate, and the
    generic filter's copies cost four times the arithmetic."""

    __slots__ = ("P", "R", "x")

    def __init__(self, z: np.ndarray, r: np.ndarray):
        self.x = z.reshape(4, 1).copy()
        self.P = r.copy()
        self.R = r.copy()

    def predict(self, F: np.ndarray, Q: np.ndarray) -> None:
        """``x = F x``, ``P = F P F' + Q``."""
        self.x = np.dot(F, self.x)
        self.P = np.dot(np.dot(F, self.P), F.T) + Q

    def update(self, z: np.ndarray) -> None:
        """Fold in the report ``z`` (4, 1): the gain from ``S = P + R``, the covariance in Joseph form."""
        k = np.dot(self.P, np.linalg.inv(self.P + self.R))
        self.x = self.x + np.dot(k, z - self.x)
        i_kh = _EYE4 - k
        self.P = np.dot(np.dot(i_kh, self.P), i_kh.T) + np.dot(np.dot(k, self.R), k.T)


_EYE4 = np.eye(4)


def cv_transition(dt_s: float) -> np.ndarray:
    """(4, 4) constant-velocity transition over ``dt_s`` for the state ``[x, y, vx, vy]``."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt_s
    return f


def cv_process_noise(dt_s: float, accel_std: float) -> np.ndarray:
    """(4, 4) continuous white-noise-acceleration covariance over ``dt_s`` for ``[x, y, vx, vy]``
    (per axis ``[[dt^3/3, dt^2/2], [dt^2/2, dt]] * accel_std^2``, ``accel_std^2`` per second)."""
    pp, pv, vv = dt_s**3 / 3.0, dt_s**2 / 2.0, dt_s
    q = np.array([[pp, 0.0, pv, 0.0], [0.0, pp, 0.0, pv], [pv, 0.0, vv, 0.0], [0.0, pv, 0.0, vv]])
    return q * accel_std**2


class NeighbourTracker:
    """One constant-velocity Kalman filter per team mate (see the module docstring).

    ``accel_std`` units/s^2, ``pos_std`` units, ``vel_std`` units/s: the process noise and the
    reports' noise; ``max_predict_s``: the longest extrapolation. Arrays: ``pos`` / ``vel``
    (U, 2) in vehicle index order; ``known`` (U,) bool (a report has arrived); ``time_s`` (U,)
    the newest report's time (-inf before the first)."""

    def __init__(self, n_uav: int, accel_std: float, pos_std: float, vel_std: float, max_predict_s: float = 1.0):
        for name, value in (("accel_std", accel_std), ("pos_std", pos_std), ("vel_std", vel_std),
                            ("max_predict_s", max_predict_s)):
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"the neighbour tracker's {name} must be a finite number > 0, got {value!r}.")
        self.n_uav = int(n_uav)
        self.accel_std = float(accel_std)
        self.max_predict_s = float(max_predict_s)
        self.r = np.diag([pos_std**2, pos_std**2, vel_std**2, vel_std**2])
        self.filters: list[CvFilter | None] = [None] * self.n_uav
        self.time_s = np.full(self.n_uav, -math.inf)
        self.known = np.zeros(self.n_uav, bool)
        self.updates = np.zeros(self.n_uav, np.int64)
        self.stale = 0
        self._pos = np.zeros((self.n_uav, 2))
        self._vel = np.zeros((self.n_uav, 2))
        self._std = np.zeros(self.n_uav)
        self._dt = np.full(self.n_uav, math.nan)   # extrapolation of the last predict() (nan: unknown)
        self._fq_dt = math.nan                     # the gap the cached F and Q are for
        self._f = self._q = np.eye(4)

    def update(self, j: int, t_s: float, pos: tuple[float, float] | np.ndarray,
               vel: tuple[float, float] | np.ndarray) -> bool:
        """Fold in mate ``j``'s report sampled at ``t_s``. Returns False (and counts it in
        ``stale``) for a report no newer than the filter's state, or one that is not finite."""
        z = np.array([pos[0], pos[1], vel[0], vel[1]], dtype=np.float64)
        if not (np.isfinite(z).all() and math.isfinite(t_s)):
            return False
        kf = self.filters[j]
        if kf is None:
            self.filters[j] = CvFilter(z, self.r)
        elif t_s <= self.time_s[j]:
            self.stale += 1
            return False
        else:
            dt = float(t_s - self.time_s[j])
            if not abs(dt - self._fq_dt) <= 1e-9:   # reports come at the relay's fixed rate: one dt, built once
                self._fq_dt, self._f, self._q = dt, cv_transition(dt), cv_process_noise(dt, self.accel_std)
            kf.predict(F=self._f, Q=self._q)
            kf.update(z.reshape(4, 1))
        self.time_s[j] = t_s
        self.known[j] = True
        self.updates[j] += 1
        return True

    def forget(self, j: int) -> None:
        """Drop mate ``j``'s filter (it left the mission)."""
        self.filters[j] = None
        self.time_s[j] = -math.inf
        self.known[j] = False

    def predict(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Every known mate's position (U, 2) units and velocity (U, 2) units/s extrapolated to
        ``now_s`` (views of internal buffers, rows of unknown mates zero); the position std of
        each prediction is in :attr:`pos_std_now` (computed when asked for: the covariance
        costs ~30 us a mate, more than the prediction, and a decision does not need it)."""
        for j, kf in enumerate(self.filters):
            if kf is None:
                self._pos[j] = self._vel[j] = 0.0
                self._dt[j] = math.nan
                continue
            dt = min(max(now_s - self.time_s[j], 0.0), self.max_predict_s) if math.isfinite(now_s) else 0.0
            x = kf.x[:, 0]
            self._pos[j] = x[:2] + x[2:] * dt
            self._vel[j] = x[2:]
            self._dt[j] = dt
        return self._pos, self._vel

    @property
    def pos_std_now(self) -> np.ndarray:
        """(U,) position std (units, the larger axis) of the last :meth:`predict`'s extrapolation,
        from each filter's covariance as it is now; inf if unknown."""
        for j, kf in enumerate(self.filters):
            dt = self._dt[j]
            if kf is None or math.isnan(dt):
                self._std[j] = math.inf
                continue
            if dt > 0.0:
                f = cv_transition(dt)
                p = f @ kf.P @ f.T + cv_process_noise(dt, self.accel_std)
            else:
                p = kf.P
            self._std[j] = math.sqrt(max(p[0, 0], p[1, 1]))
        return self._std
