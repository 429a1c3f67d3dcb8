"""The simulator's two clocks: real time, and lockstep (as fast as the agents answer).

Both advance the vehicles in steps of one control period ``period_s``; they differ in when a
step may start. Between steps the simulator services the vehicles' sockets, so commands and
setpoints take effect at the next step.

**Real time** (:class:`RealTimeClock`): step ``k`` starts at wall time ``t0 + k * period_s``.
Simulation time is wall time since the start. ``lateness_s`` records how late each step started
(the loop jitter); a step more than ``max_late_periods`` periods late resynchronises the schedule
instead of bursting to catch up (counted in ``resyncs``).

**Lockstep** (:class:`LockstepClock`): simulation time is ``k * period_s`` and only moves when
every vehicle's client is done with the current step. The protocol, which any MAVLink client
can speak (the hgam dialect's HGAM_LOCKSTEP, id 43103):

1. At the start of step ``k`` each vehicle sends its telemetry due at ``k * period_s``, then
   ``HGAM_LOCKSTEP(step=k, time_usec=k * period_s, period_us, target_system=0)``.
2. The client of vehicle ``i`` reads that telemetry, sends its commands and setpoints for the
   step, then answers ``HGAM_LOCKSTEP(step=k, target_system=i + 1)``. A SET_POSITION_TARGET_LOCAL_NED
   received after the announcement also counts as done (``lockstep_on_setpoint``, on by default),
   so a client that streams one setpoint per step needs no custom message at all.
   A client whose setpoints stand unchanged for the next steps may say so in its answer
   (``hold_until_step`` > ``k``) and send nothing until then: the clock does not wait for it
   through that step (at most half of COM_OF_LOSS_T ahead), unless the vehicle's arming state
   or mode changes first (the HEARTBEAT sent with that step tells the client, which then answers
   again). The flying agent holds between decisions, so 8 of every 10
   periods of a mission step need no answer; the vehicle flies the same setpoint either way, so
   the trajectories are the same.
3. When every vehicle is done the simulator steps the physics by ``period_s`` and goes to 1
   with ``k + 1``. Frames arrive in order on loopback UDP, so the setpoints of step ``k`` are
   applied before the step: the same client decisions give the same trajectories, bit for bit.

While it waits, each vehicle repeats its HGAM_LOCKSTEP (and so stays discoverable) every
``beacon_s`` of wall time. A client that has not answered after ``timeout_s`` of wall time is
skipped for that step (counted in ``timeouts``); one that had been answering is then not waited
for again until it answers (one still starting up, never heard, is waited for at every step): the
run goes on at full speed with the others, but it is no longer deterministic, so determinism
claims should check ``timeouts == 0``. A client that leaves says so
(``HGAM_LOCKSTEP(step=0xFFFFFFFF)``): the clock stops waiting for it at once. MAVSDK cannot send custom
messages and streams setpoints on its own 20 Hz wall clock; MAVSDK clients fly the real-time clock.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from hgam_fly.errors import SimConfigError


class ClockHost(Protocol):
    """What a clock needs from the simulator while it waits."""

    def service(self, timeout_s: float) -> None:
        """Handle socket input for up to ``timeout_s`` wall seconds."""

    def all_ready(self) -> bool:
        """Lockstep: every vehicle's client is done with the current step."""

    def beacon(self) -> None:
        """Lockstep: repeat the current step's announcement."""

    def timed_out(self) -> None:
        """Lockstep: the wait for the current step ran out (the silent clients are gone)."""

    def stop_requested(self) -> bool: ...


def _check_period(period_s: float) -> float:
    if not (period_s > 0.0 and period_s < 10.0):
        raise SimConfigError(f"the control period must be in (0, 10) seconds, got period_s={period_s}.")
    return float(period_s)


@dataclass
class RealTimeClock:
    """Steps at wall-clock pace; simulation time is wall time since :meth:`start`."""

    period_s: float = 0.01
    max_late_periods: float = 5.0
    realtime: bool = field(default=True, init=False)
    step: int = field(default=0, init=False)
    # the last million step start delays (about 3 h at 100 Hz): bounded memory on long runs
    lateness_s: deque = field(default_factory=lambda: deque(maxlen=1_000_000), init=False)
    resyncs: int = field(default=0, init=False)
    _t0: float = field(default=0.0, init=False)
    _offset: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        self.period_s = _check_period(self.period_s)

    def start(self) -> None:
        self._t0 = time.perf_counter()
        self.step = 0

    def now_s(self) -> float:
        return time.perf_counter() - self._t0 if self._t0 else 0.0

    @property
    def sim_time_s(self) -> float:
        return self.step * self.period_s

    def wait(self, host: ClockHost) -> None:
        """Service input until the next step's start time."""
        deadline = self._t0 + self._offset + (self.step + 1) * self.period_s
        # bounded: each pass waits for input or the deadline, whichever comes first
        for _ in range(1_000_000):
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0 or host.stop_requested():
                break
            host.service(remaining)
        late = time.perf_counter() - deadline
        self.lateness_s.append(late)
        if late > self.max_late_periods * self.period_s:
            self._offset += late
            self.resyncs += 1

    def advance(self) -> None:
        self.step += 1


@dataclass
class LockstepClock:
    """Steps when every vehicle's client is done (see the module docstring for the protocol).

    ``spin_s``: while the clients' answers have been coming within that many wall seconds (a
    running average of the waits), the clock polls the sockets without sleeping for that long
    before it sleeps: a process asleep on a virtual machine takes tens of microseconds to wake,
    as long as a fast client's whole answer. Clients that take longer (agents deciding) find it
    asleep at once; 0 never polls."""

    period_s: float = 0.02
    timeout_s: float = 5.0
    beacon_s: float = 0.5
    spin_s: float = 300e-6
    realtime: bool = field(default=False, init=False)
    step: int = field(default=0, init=False)
    timeouts: int = field(default=0, init=False)
    wait_total_s: float = field(default=0.0, init=False)   # wall time spent waiting for clients
    typical_wait_s: float = field(default=0.0, init=False)  # running average of the waits that waited

    def __post_init__(self) -> None:
        self.period_s = _check_period(self.period_s)
        if not self.timeout_s > 0.0:
            raise SimConfigError(f"the lockstep timeout must be > 0 seconds, got timeout_s={self.timeout_s}.")
        if not 0.0 <= self.spin_s < 0.1:
            raise SimConfigError(f"the lockstep spin must be in [0, 0.1) seconds, got spin_s={self.spin_s}.")

    def start(self) -> None:
        self.step = 0

    def now_s(self) -> float:
        return self.step * self.period_s

    @property
    def sim_time_s(self) -> float:
        return self.step * self.period_s

    def wait(self, host: ClockHost) -> None:
        """Service input until every client is done with the step, or the timeout."""
        start = time.perf_counter()
        deadline = start + self.timeout_s
        next_beacon = start + self.beacon_s
        spin_until = start + (self.spin_s if self.typical_wait_s < self.spin_s else 0.0)
        waited = False
        for _ in range(10_000_000):
            if host.all_ready() or host.stop_requested():
                break
            waited = True
            now = time.perf_counter()
            if now >= deadline:
                self.timeouts += 1
                host.timed_out()
                break
            if now >= next_beacon:
                host.beacon()
                next_beacon = now + self.beacon_s
            host.service(0.0 if now < spin_until else min(deadline, next_beacon) - now)
        took = time.perf_counter() - start
        self.wait_total_s += took
        if waited:
            self.typical_wait_s += 0.1 * (took - self.typical_wait_s)

    def advance(self) -> None:
        self.step += 1


Clock = RealTimeClock | LockstepClock
ClockFactory = Callable[[], Clock]
