"""A scripted lockstep client: flies every vehicle of a simulator through a fixed plan.

    client = ScriptedLockstepClient(ports=[14540, 14541, 14542], steps=1500)
    stats = client.run(max_wall_s=60)

Per vehicle and lockstep step ``k`` (see :mod:`hgam_fly.sim.clock`): at step ``arm_step`` it
sends an arm command, at ``takeoff_step`` a takeoff, at ``offboard_step`` the switch to
OFFBOARD; at every step it sends one SET_POSITION_TARGET_LOCAL_NED (zero velocity before
offboard, then a circle of ``speed_m_s`` with a phase per vehicle), which also tells the
simulator the client is done with the step. Every decision depends on ``k`` alone, never on wall
time or on when an acknowledgement arrived, so two runs give the same trajectories.

It is what the lockstep benchmark and the determinism test drive the simulator with, and a
template for an agent that speaks the lockstep protocol.
"""

from __future__ import annotations

import math
import select
import time
from dataclasses import dataclass, field

from hgam_fly.errors import SimConfigError
from hgam_fly.link.client import VehicleLink
from hgam_fly.link.dialect import load_dialect


@dataclass
class ScriptedPlan:
    """When each action happens, in lockstep steps (50 Hz by default: 50 steps = 1 s)."""

    steps: int = 1500
    arm_step: int = 1
    takeoff_step: int = 2
    offboard_step: int = 150
    speed_m_s: float = 3.0
    turn_period_steps: int = 500
    explicit_ack: bool = False     # also send HGAM_LOCKSTEP after the setpoint


@dataclass
class ClientStats:
    answered: list[int] = field(default_factory=list)   # steps answered per vehicle
    wall_s: float = 0.0
    messages: int = 0      # HGAM_LOCKSTEP messages read


class ScriptedLockstepClient:
    """One process's client for several vehicles (one UDP socket each)."""

    def __init__(self, ports: list[int], host: str = "127.0.0.1", plan: ScriptedPlan | None = None,
                 signing_key: bytes | None = None, spin_s: float = 0.0) -> None:
        """``spin_s``: after each input, poll the sockets without sleeping for that long before
        sleeping: a client with a core of its own answers the next step sooner (a process asleep
        on a virtual machine takes tens of microseconds to wake). 0: always sleep."""
        if not 0.0 <= spin_s < 0.1:
            raise SimConfigError(f"the client's spin_s must be in [0, 0.1) seconds, got {spin_s}.")
        self.spin_s = spin_s
        self.plan = plan or ScriptedPlan()
        self.links = [VehicleLink(p, host, target_system=i + 1, signing_key=signing_key, link_id=i + 1)
                      for i, p in enumerate(ports)]
        m = load_dialect()
        # the one message this client reads (the plan needs no telemetry; an agent would add
        # LOCAL_POSITION_NED and its mission messages, HGAM_*): read from its field values
        self._lockstep_id = m.MAVLINK_MSG_ID_HGAM_LOCKSTEP
        self._step_field = m.MAVLink_hgam_lockstep_message.fieldnames.index("step")
        self._answered = [-1] * len(self.links)

    def close(self) -> None:
        for link in self.links:
            link.close()

    def __enter__(self) -> ScriptedLockstepClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _act(self, v: int, k: int) -> None:
        link, plan = self.links[v], self.plan
        m = link.dialect
        if k == plan.arm_step:
            link.send(link.mav.command_long_encode(v + 1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        elif k == plan.takeoff_step:
            nan = math.nan
            link.send(link.mav.command_long_encode(v + 1, 1, m.MAV_CMD_NAV_TAKEOFF, 0, -1, 0, 0, nan, nan, nan, nan))
        elif k == plan.offboard_step:
            link.send(link.mav.command_long_encode(v + 1, 1, m.MAV_CMD_DO_SET_MODE, 0,
                                                   m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0, 0, 0, 0, 0))
        if k >= plan.offboard_step:
            phase = 2.0 * math.pi * (k / plan.turn_period_steps + v / max(len(self.links), 1))
            link.set_velocity_ned(plan.speed_m_s * math.cos(phase), plan.speed_m_s * math.sin(phase), 0.0)
        else:
            link.set_velocity_ned(0.0, 0.0, 0.0)
        if plan.explicit_ack:
            link.lockstep_done(k)
        self._answered[v] = k

    def run(self, max_wall_s: float = 60.0, idle_timeout_s: float = 2.0) -> ClientStats:
        """Answer lockstep steps until every vehicle reached ``plan.steps``, nothing came for
        ``idle_timeout_s``, or ``max_wall_s`` passed."""
        start = time.perf_counter()
        last_input = start
        socks = [link.sock for link in self.links]
        vehicle_of = {sock: v for v, sock in enumerate(socks)}
        answered, steps = self._answered, self.plan.steps
        stats = ClientStats()
        while min(answered) < steps:
            now = time.perf_counter()
            if now - start > max_wall_s or now - last_input > idle_timeout_s:
                break
            readable, _, _ = select.select(socks, [], [], 0.0 if now - last_input < self.spin_s else 0.1)
            if not readable:
                continue
            last_input = time.perf_counter()
            for sock in readable:
                v = vehicle_of[sock]
                # one datagram per socket and wake-up: a vehicle sends one per step, and select
                # reports the socket again if more are waiting (no read that comes back empty)
                for values in self.links[v].pump_fields(self._lockstep_id, max_datagrams=1):
                    stats.messages += 1
                    step = values[self._step_field]
                    if step > answered[v]:
                        self._act(v, int(step))
        stats.answered = list(answered)
        stats.wall_s = time.perf_counter() - start
        return stats
