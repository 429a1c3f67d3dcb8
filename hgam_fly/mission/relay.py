"""The team radio: shared states from one UAV to its mates, with latency, jitter and loss.

    relay = TeamRelay(n_vehicles=3, latency_s=0.05, jitter_s=0.02, loss=0.1, seed=0)
    relay.publish(state, now_s=t)            # state.vehicle broadcasts to every mate
    for receiver, state in relay.deliver(now_s=t + 0.1):
        ...                                  # the endpoint of `receiver` sends HGAM_TEAM_STATE

Every (sender, receiver) copy is lost with probability ``loss``; a kept copy arrives after
``latency_s + U(0, jitter_s)`` seconds of simulation time, so copies can overtake each other
(receivers keep the newest by its ``time_s``). Draws come from one generator seeded with
``seed`` in publication order: the same publications at the same simulated times give the
same deliveries. ``max_pending`` bounds the queue; past it the oldest copies are dropped and
counted in ``overflow``.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from hgam_fly.errors import MissionError
from hgam_fly.mission.payload import SharedState


@dataclass
class RelayCounters:
    published: int = 0
    delivered: int = 0
    lost: int = 0
    overflow: int = 0


class TeamRelay:
    """Deterministic lossy, delayed broadcast between ``n_vehicles`` team mates."""

    def __init__(self, n_vehicles: int, latency_s: float = 0.0, jitter_s: float = 0.0, loss: float = 0.0,
                 seed: int = 0, max_pending: int = 100_000) -> None:
        if n_vehicles < 1:
            raise MissionError(f"the team relay needs at least one vehicle, got n_vehicles={n_vehicles}.")
        for name, value in (("latency_s", latency_s), ("jitter_s", jitter_s)):
            if not (value >= 0.0 and np.isfinite(value)):
                raise MissionError(f"relay {name} must be a finite number of seconds >= 0, got {value}.")
        if not 0.0 <= loss <= 1.0:
            raise MissionError(f"relay loss is a probability in [0, 1], got {loss}.")
        self.n_vehicles = n_vehicles
        self.latency_s = float(latency_s)
        self.jitter_s = float(jitter_s)
        self.loss = float(loss)
        self.max_pending = int(max_pending)
        self.counters = RelayCounters()
        self._rng = np.random.default_rng(seed)
        self._queue: list[tuple[float, int, int, SharedState]] = []
        self._seq = 0

    def publish(self, state: SharedState, now_s: float) -> None:
        """Broadcast ``state`` from ``state.vehicle`` to every other vehicle."""
        self.counters.published += 1
        receivers = [j for j in range(self.n_vehicles) if j != state.vehicle]
        if not receivers:
            return
        draws = self._rng.random((len(receivers), 2))
        for j, (u_loss, u_jit) in zip(receivers, draws, strict=True):
            if u_loss < self.loss:
                self.counters.lost += 1
                continue
            due = now_s + self.latency_s + self.jitter_s * float(u_jit)
            heapq.heappush(self._queue, (due, self._seq, j, state))
            self._seq += 1
        if len(self._queue) > self.max_pending:
            excess = len(self._queue) - self.max_pending
            self._queue = heapq.nsmallest(self.max_pending, self._queue, key=lambda e: -e[1])
            heapq.heapify(self._queue)
            self.counters.overflow += excess

    def deliver(self, now_s: float) -> list[tuple[int, SharedState]]:
        """Copies due by ``now_s``, in arrival order: ``(receiver, state)``."""
        out = []
        # a tiny tolerance so that a delivery due exactly at a step time lands in that step
        horizon = now_s + 1e-9
        while self._queue and self._queue[0][0] <= horizon:
            _, _, j, state = heapq.heappop(self._queue)
            out.append((j, state))
        self.counters.delivered += len(out)
        return out

    @property
    def pending(self) -> int:
        return len(self._queue)
