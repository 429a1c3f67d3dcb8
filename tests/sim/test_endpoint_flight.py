"""The MAVSDK flight, with pymavlink alone (through :class:`hgam_fly.link.client.VehicleLink`):
arm, take off, offboard refused without setpoints, velocity flight, battery, Hold, and the
offboard-loss failsafe as a client sees it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hgam_fly.errors import LinkError
from hgam_fly.link.client import VehicleLink
from hgam_fly.link.px4 import PX4_AUTO_SUB, PX4_MAIN
from hgam_fly.sim.runner import SimConfig, Simulator
from tests.sim.fakes import free_base_port

SPEED_M_S = 5.0
HOLD = (PX4_MAIN["AUTO"], PX4_AUTO_SUB["LOITER"])
OFFBOARD = (PX4_MAIN["OFFBOARD"], 0)


def _stream(link: VehicleLink, seconds: float, v_ned: tuple[float, float, float], rate_hz: float = 20.0) -> list:
    """Send velocity setpoints at ``rate_hz`` for ``seconds``; return the LOCAL_POSITION_NED seen meanwhile."""
    seen = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.set_velocity_ned(*v_ned)
        seen += [(time.monotonic(), m) for m in link.pump(1.0 / rate_hz) if m.get_type() == "LOCAL_POSITION_NED"]
    return seen


@pytest.mark.slow
def test_pymavlink_flight_offboard_velocity_hold_and_failsafe():
    from hgam_fly.sim.fleet import Fleet

    base = free_base_port(1)
    cfg = SimConfig(realtime=True, base_port=base, bind_base_port=base + 2000)
    with Simulator(Fleet(1), cfg) as sim, VehicleLink(base) as link:
        thread = sim.start_background(max_wall_s=60.0)
        try:
            link.wait_heartbeat(5.0)
            link.wait_message("SYS_STATUS", 2.0)
            m = link.dialect
            assert link.latest["SYS_STATUS"].onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK
            assert link.mode == HOLD and not link.armed

            with pytest.raises(LinkError, match="MAV_RESULT_DENIED"):
                link.set_offboard()                    # no setpoint has streamed yet
            link.arm()
            link.wait_until(lambda: link.armed, 2.0, "armed heartbeat")
            link.takeoff()
            link.wait_until(lambda: link.latest["LOCAL_POSITION_NED"].z < -2.0 and link.mode == HOLD, 15.0,
                            "takeoff to Hold above 2 m")

            _stream(link, 0.3, (0.0, 0.0, 0.0))
            link.set_offboard()
            link.wait_until(lambda: link.mode == OFFBOARD, 2.0, "offboard heartbeat")
            _stream(link, 2.5, (SPEED_M_S, 0.0, 0.0))
            window = _stream(link, 2.0, (SPEED_M_S, 0.0, 0.0))
            t = np.array([w[0] for w in window])
            xy = np.array([(w[1].x, w[1].y) for w in window])
            assert len(window) > 30                    # 30 Hz LOCAL_POSITION_NED
            speed_north = np.polyfit(t, xy[:, 0], 1)[0]
            assert speed_north == pytest.approx(SPEED_M_S, rel=0.10)
            assert abs(xy[-1, 1] - xy[0, 1]) < 0.5
            bat = link.wait_message("BATTERY_STATUS", 2.0)
            assert 0 < bat.battery_remaining <= 100 and bat.voltages[0] > 0

            link.set_hold()
            link.wait_until(lambda: link.mode == HOLD, 1.0, "Hold heartbeat")

            # offboard again, then the setpoints stop: Hold within COM_OF_LOSS_T (+ detection)
            _stream(link, 0.3, (0.0, 0.0, 0.0))
            link.set_offboard()
            link.wait_until(lambda: link.mode == OFFBOARD, 2.0, "offboard heartbeat")
            _stream(link, 0.5, (0.0, 0.0, 0.0))
            stopped = time.monotonic()
            loss_s = link.get_param("COM_OF_LOSS_T")
            link.wait_until(lambda: link.mode == HOLD, loss_s + 1.0, "offboard-loss failsafe")
            assert time.monotonic() - stopped < loss_s + 0.3
        finally:
            sim.stop()
            thread.join(10.0)
    c = sim.result.counters[0]
    assert c["dropped"] == 0 and c["handler_errors"] == 0 and c["setpoints_accepted"] > 80
