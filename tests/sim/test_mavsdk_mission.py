"""The real MAVSDK client (``mavsdk`` 4.x from PyPI) flies missions on a simulated vehicle over real
UDP on 127.0.0.1: upload, download (the same items back), start from the ground (the vehicle climbs
first, as PX4 inserts a take-off), pause (Hold) and resume, finish, clear; and a global position
setpoint in offboard."""

from __future__ import annotations

import math
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", minversion="4")

from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from tests.sim.mavsdk_vehicle import mavsdk_vehicle, until  # noqa: E402

EARTH_M = 6_378_137.0     # the simulator's flat earth (hgam_fly.link.geodesy.EARTH_RADIUS_M)
NAN = math.nan


def _lat_lon(home, north_m: float, east_m: float) -> tuple[float, float]:
    lat = home.latitude_deg + math.degrees(north_m / EARTH_M)
    lon = home.longitude_deg + math.degrees(east_m / (EARTH_M * math.cos(math.radians(home.latitude_deg))))
    return lat, lon


def _item(home, north_m: float, east_m: float, alt_m: float, loiter_s: float = NAN) -> MissionItem:
    lat, lon = _lat_lon(home, north_m, east_m)
    return MissionItem(lat, lon, alt_m, 6.0, math.isnan(loiter_s), NAN, NAN, MissionItem.CameraAction.NONE,
                       loiter_s, NAN, NAN, NAN, NAN, MissionItem.VehicleAction.NONE)


@pytest.fixture
def vehicle():
    with mavsdk_vehicle(1) as (sim, system):
        telemetry = Telemetry(system)
        until(lambda: telemetry.health().is_global_position_ok and telemetry.health().is_armable, 10.0, "healthy")
        home = until(telemetry.home, 5.0, "home position")
        yield sim, system, telemetry, home


@pytest.mark.slow
def test_mavsdk_uploads_downloads_flies_pauses_and_clears_a_mission(vehicle):
    sim, system, telemetry, home = vehicle
    mission, action = Mission(system), Action(system)
    legs = [(25.0, 0.0, 12.0, 2.0), (25.0, 20.0, 12.0, NAN), (0.0, 20.0, 8.0, NAN)]
    plan = MissionPlan([_item(home, n, e, alt, hold) for n, e, alt, hold in legs])
    mission.upload_mission(plan)

    back = mission.download_mission()
    assert len(back.mission_items) == 3
    for got, want in zip(back.mission_items, plan.mission_items, strict=False):
        assert got.latitude_deg == pytest.approx(want.latitude_deg, abs=2e-7)
        assert got.longitude_deg == pytest.approx(want.longitude_deg, abs=2e-7)
        assert got.relative_altitude_m == pytest.approx(want.relative_altitude_m, abs=1e-3)

    action.arm()
    mission.start_mission()
    until(lambda: telemetry.flight_mode() == FlightMode.MISSION, 5.0, "mission mode")
    # from the ground: straight up first, then north to the first item
    until(lambda: telemetry.position_velocity_ned().position.down_m < -5.0, 15.0, "the inserted climb")
    p = telemetry.position_velocity_ned().position
    assert math.hypot(p.north_m, p.east_m) < 2.0
    until(lambda: mission.mission_progress().current >= 1, 30.0, "first item reached")

    mission.pause_mission()
    until(lambda: telemetry.flight_mode() == FlightMode.HOLD, 5.0, "Hold on pause")
    time.sleep(1.5)
    a = telemetry.position_velocity_ned().position
    time.sleep(1.5)
    b = telemetry.position_velocity_ned().position
    assert math.hypot(b.north_m - a.north_m, b.east_m - a.east_m) < 0.5          # paused: it holds
    assert not mission.is_mission_finished()

    mission.start_mission()                                                      # resume at the current item
    until(mission.is_mission_finished, 40.0, "mission finished")
    # finished on reaching the last item (within NAV_ACC_RAD, 2 m); it then holds that point in Mission
    until(lambda: (p := telemetry.position_velocity_ned().position) and math.hypot(p.north_m, p.east_m - 20.0) < 1.0
          and abs(p.down_m + 8.0) < 1.0, 10.0, "holding the last item")
    assert telemetry.flight_mode() == FlightMode.MISSION
    assert mission.mission_progress().total == 3

    mission.clear_mission()
    assert len(mission.download_mission().mission_items) == 0
    endpoint = sim.endpoints[0]
    assert endpoint.mission.counters.uploads == 1 and endpoint.mission.counters.uploads_refused == 0
    assert endpoint.counters.handler_errors == 0


@pytest.mark.slow
def test_mavsdk_imports_a_plan_file_and_uploads_it(vehicle, tmp_path):
    """A .plan file as ``hgam-fly plan`` writes it, read by MAVSDK's own QGroundControl importer and
    uploaded with MissionRaw: the vehicle holds the same items."""
    from mavsdk.plugins.mission_raw import MissionRaw

    from hgam_fly.link.mission_client import MissionItemInt
    from hgam_fly.link.qgc_plan import write_plan

    sim, system, _, home = vehicle
    lat, lon = _lat_lon(home, 15.0, 5.0)
    items = [MissionItemInt.takeoff(10.0), MissionItemInt.speed(5.0),
             MissionItemInt.waypoint(lat, lon, 10.0, hold_s=1.0, accept_m=1.5),
             MissionItemInt.loiter_time(lat, lon, 12.0, 3.0)]
    path = write_plan(tmp_path / "vehicle-1.plan", items, (home.latitude_deg, home.longitude_deg,
                                                           home.absolute_altitude_m), 5.0)
    raw = MissionRaw(system)
    imported = raw.import_qgroundcontrol_mission(str(path))
    assert [it.command for it in imported.mission_items] == [22, 178, 16, 19]
    raw.upload_mission(imported.mission_items)
    held = sim.endpoints[0].mission.items
    assert [(it.command, it.x, it.y) for it in held[2:]] == [(16, items[2].x, items[2].y), (19, items[3].x, items[3].y)]
    assert held[2].param1 == 1.0 and held[3].param1 == 3.0 and held[3].z == pytest.approx(12.0)


@pytest.mark.slow
def test_mavsdk_global_position_setpoint_in_offboard(vehicle):
    """``offboard.set_position_global`` (SET_POSITION_TARGET_GLOBAL_INT, altitude above home): the
    vehicle flies to the point and holds it."""
    from mavsdk.plugins.offboard import Offboard, PositionGlobalYaw

    sim, system, telemetry, home = vehicle
    action, offboard = Action(system), Offboard(system)
    action.arm()
    action.takeoff()
    until(lambda: telemetry.flight_mode() == FlightMode.HOLD and
           telemetry.position_velocity_ned().position.down_m < -2.0, 20.0, "take-off to Hold")
    lat, lon = _lat_lon(home, 20.0, -10.0)
    target = PositionGlobalYaw(lat, lon, 12.0, 0.0, PositionGlobalYaw.AltitudeType.REL_HOME)
    offboard.set_position_global(target)
    offboard.start()
    until(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 5.0, "offboard")
    p = until(lambda: (q := telemetry.position_velocity_ned().position) and
               math.hypot(q.north_m - 20.0, q.east_m + 10.0) < 1.0 and abs(q.down_m + 12.0) < 1.0 and q,
               30.0, "arrival at the global setpoint")
    assert p is not None
    assert sim.endpoints[0].counters.setpoints_rejected == 0 and sim.endpoints[0].counters.setpoints_accepted > 10
