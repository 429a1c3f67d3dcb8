"""A real MAVSDK client (``mavsdk`` 4.x from PyPI, C++ core over ctypes) flies a simulated vehicle
over real UDP on 127.0.0.1: connect, healthy, arm, take off, offboard after a first setpoint,
velocity flight, battery, and offboard.stop() leaves the vehicle in Hold."""

from __future__ import annotations

import math
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", minversion="4")

from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, OffboardError, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

from tests.sim.mavsdk_vehicle import mavsdk_vehicle, until  # noqa: E402

SPEED_M_S = 5.0


@pytest.mark.slow
def test_mavsdk_flies_a_simulated_vehicle_in_offboard_velocity():
    with mavsdk_vehicle(2, max_wall_s=60.0) as (sim, system):
        telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)

        health = until(lambda: (h := telemetry.health()).is_global_position_ok and h.is_local_position_ok
                       and h.is_home_position_ok and h.is_armable and h, 10.0, "healthy")
        assert health.is_armable
        assert telemetry.landed_state() == LandedState.ON_GROUND

        with pytest.raises(OffboardError):
            offboard.start()                       # MAVSDK itself refuses without a setpoint

        action.arm()
        until(telemetry.armed, 5.0, "armed telemetry")
        action.takeoff()
        until(lambda: telemetry.position_velocity_ned().position.down_m < -2.0, 15.0, "climb above 2 m")
        until(lambda: telemetry.flight_mode() == FlightMode.HOLD, 10.0, "takeoff ending in Hold")

        offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        offboard.start()
        until(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 5.0, "offboard mode")
        offboard.set_velocity_ned(VelocityNedYaw(SPEED_M_S, 0.0, 0.0, 0.0))
        time.sleep(2.5)                            # MPC_ACC_HOR 3 m/s^2: 5 m/s within ~2 s
        a, t_a = telemetry.position_velocity_ned(), time.monotonic()
        time.sleep(2.0)
        b, t_b = telemetry.position_velocity_ned(), time.monotonic()
        speed = (b.position.north_m - a.position.north_m) / (t_b - t_a)
        assert speed == pytest.approx(SPEED_M_S, rel=0.10)
        assert abs(b.position.east_m - a.position.east_m) < 0.5
        assert b.velocity.north_m_s == pytest.approx(SPEED_M_S, rel=0.10)

        battery = telemetry.battery()
        assert 0.0 < battery.remaining_percent <= 100.0
        assert battery.voltage_v > 0.0

        offboard.stop()
        until(lambda: telemetry.flight_mode() == FlightMode.HOLD, 3.0, "Hold after offboard.stop()")
    counters = sim.result.counters[0]
    assert counters["setpoints_accepted"] > 40 and counters["dropped"] == 0 and counters["handler_errors"] == 0


@pytest.mark.slow
def test_mavsdk_goto_location_flies_there_and_hold_stays():
    """``action.goto_location`` (MAV_CMD_DO_REPOSITION as COMMAND_INT): the vehicle flies to the point
    and holds there (AUTO.LOITER); ``action.hold`` afterwards keeps it; refused on the ground."""
    from mavsdk.plugins.action import ActionError

    with mavsdk_vehicle(1, max_wall_s=90.0) as (_, system):
        telemetry, action = Telemetry(system), Action(system)
        until(lambda: telemetry.health().is_global_position_ok and telemetry.health().is_armable, 10.0, "healthy")
        home = until(telemetry.home, 5.0, "home position")
        with pytest.raises(ActionError):
            action.goto_location(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m + 10, 0.0)
        action.arm()
        action.takeoff()
        until(lambda: telemetry.flight_mode() == FlightMode.HOLD and
              telemetry.position_velocity_ned().position.down_m < -2.0, 20.0, "take-off to Hold")
        # 30 m north, 20 m east, 15 m above home (the simulator's flat earth, radius 6371 km)
        lat = home.latitude_deg + math.degrees(30.0 / 6_371_000)
        lon = home.longitude_deg + math.degrees(20.0 / (6_371_000 * math.cos(math.radians(home.latitude_deg))))
        action.goto_location(lat, lon, home.absolute_altitude_m + 15.0, 90.0)
        until(lambda: telemetry.flight_mode() == FlightMode.HOLD, 5.0, "Hold while going there")
        pos = until(lambda: (p := telemetry.position_velocity_ned().position) and
                    math.hypot(p.north_m - 30.0, p.east_m - 20.0) < 1.0 and abs(p.down_m + 15.0) < 1.0 and p,
                    30.0, "arrival at the goto target")
        action.hold()
        time.sleep(2.0)
        p = telemetry.position_velocity_ned().position
        assert telemetry.flight_mode() == FlightMode.HOLD
        assert math.hypot(p.north_m - pos.north_m, p.east_m - pos.east_m) < 1.0     # holds where it arrived
