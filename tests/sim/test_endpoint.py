"""The MAVLink endpoint against the in-memory fleet: ports, modes, streams, commands, parameters,
bad input. Everything runs in one thread: the test ticks the simulator and services its sockets
by hand, so every count below is exact."""

from __future__ import annotations

import math
import struct
from collections import Counter

import numpy as np
import pytest

from hgam_fly.errors import SimConfigError
from hgam_fly.link.framing import FramePacker
from hgam_fly.link.geodesy import EARTH_RADIUS_M
from hgam_fly.link.px4 import PX4_AUTO_SUB, PX4_MAIN, decode_custom_mode, encode_custom_mode
from hgam_fly.sim.endpoint import EndpointConfig, PortPlan, ranges_cm
from hgam_fly.sim.runner import SimConfig
from tests.sim.fakes import Rig

AUTO, LOITER, OFFBOARD = PX4_MAIN["AUTO"], PX4_AUTO_SUB["LOITER"], PX4_MAIN["OFFBOARD"]


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


# ---------------------------------------------------------------------------- ports

def test_port_plan_is_px4_for_small_teams_and_a_clear_block_for_large_ones():
    small = PortPlan.for_team(3)
    assert [small.remote(i)[1] for i in range(3)] == [14540, 14541, 14542]
    assert [small.bind(i)[1] for i in range(3)] == [14580, 14581, 14582]
    large = PortPlan.for_team(64)
    assert large.remote(0)[1] == 15540 and large.remote(63)[1] == 15603
    assert large.bind(63)[1] == 16603
    with pytest.raises(SimConfigError, match="14550"):
        PortPlan.for_team(11, base_port=14540)       # the 11th vehicle would talk to the GCS port
    # ArduPilot-style blocks of 10 ports: from 14540 they would reach 14550 at once, so they move too
    assert PortPlan.for_team(4, stride=10).remote(3)[1] == 15570
    assert PortPlan.for_team(4, base_port=15000, stride=10).remote(3)[1] == 15030
    with pytest.raises(SimConfigError, match="both a vehicle's own port"):
        PortPlan.for_team(3, base_port=20000, bind_base_port=20001)


def test_bad_stream_names_and_rates_are_refused():
    with pytest.raises(SimConfigError, match="unknown stream 'FOO'"):
        EndpointConfig(stream_hz={"FOO": 1.0})
    with pytest.raises(SimConfigError, match="finite"):
        EndpointConfig(stream_hz={"ATTITUDE": math.nan})


# ---------------------------------------------------------------------------- heartbeat and modes

def test_custom_mode_encoding_both_ways():
    assert encode_custom_mode(OFFBOARD) == 0x0006_0000
    assert encode_custom_mode(AUTO, LOITER) == 0x0304_0000
    for main in range(1, 8):
        for sub in range(0, 7):
            assert decode_custom_mode(encode_custom_mode(main, sub)) == (main, sub)


def test_heartbeat_reports_px4_quadrotor_mode_and_arming(rig):
    m = rig.link.dialect
    hb = rig.link.latest["HEARTBEAT"]
    assert (hb.type, hb.autopilot) == (m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4)
    assert hb.base_mode == m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.custom_mode == encode_custom_mode(AUTO, LOITER)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    got = rig.exchange()
    assert [a.result for a in got if a.get_type() == "COMMAND_ACK"] == [m.MAV_RESULT_ACCEPTED]
    # the arming change is reported at the next step, not a heartbeat period later
    got = rig.ticks(1)
    hbs = [g for g in got if g.get_type() == "HEARTBEAT"]
    assert hbs and hbs[-1].base_mode == m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED


# ---------------------------------------------------------------------------- streams

def test_streams_arrive_at_their_rates_and_set_message_interval_changes_them(rig):
    m = rig.link.dialect
    got = Counter(g.get_type() for g in rig.ticks(100))   # 100 steps of 20 ms = 2 s
    # 2 s at the default rates (a stream is due at most once per step); the first heartbeat was at t=0
    assert got["LOCAL_POSITION_NED"] in (59, 60, 61)
    assert got["ATTITUDE"] in (59, 60, 61)
    assert got["GLOBAL_POSITION_INT"] in (19, 20, 21)
    assert got["SYS_STATUS"] in (4, 5)
    assert got["EXTENDED_SYS_STATE"] in (4, 5)
    assert got["HEARTBEAT"] == 2
    assert got["BATTERY_STATUS"] in (2, 3)
    assert got["HOME_POSITION"] in (1, 2)
    assert got["OBSTACLE_DISTANCE"] == 0          # no laser provider
    rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                   m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100_000, 0, 0, 0, 0, 0))
    acks = [g for g in rig.exchange() if g.get_type() == "COMMAND_ACK"]
    assert acks[-1].result == m.MAV_RESULT_ACCEPTED
    got = Counter(g.get_type() for g in rig.ticks(100))
    assert got["LOCAL_POSITION_NED"] in (19, 20, 21)
    rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                   m.MAVLINK_MSG_ID_ATTITUDE, -1, 0, 0, 0, 0, 0))
    rig.exchange()
    assert Counter(g.get_type() for g in rig.ticks(50))["ATTITUDE"] == 0
    # an id we do not stream, or a NaN interval, is denied
    for args in ((m.MAVLINK_MSG_ID_RAW_IMU, 1e5), (m.MAVLINK_MSG_ID_ATTITUDE, math.nan)):
        rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, *args, 0, 0, 0, 0, 0))
        assert [g.result for g in rig.exchange() if g.get_type() == "COMMAND_ACK"] == [m.MAV_RESULT_DENIED]


def test_sys_status_bits_say_position_ok_and_armable_as_mavsdk_reads_them(rig):
    m = rig.link.dialect
    rig.ticks(30)
    st = rig.link.latest["SYS_STATUS"]
    gps, prearm = m.MAV_SYS_STATUS_SENSOR_GPS, m.MAV_SYS_STATUS_PREARM_CHECK
    for bit in (gps, prearm):
        assert st.onboard_control_sensors_present & bit
        assert st.onboard_control_sensors_enabled & bit
        assert st.onboard_control_sensors_health & bit
    rig.fleet.battery[0] = 0.05                  # below the fake's arming threshold
    rig.ticks(30)
    st = rig.link.latest["SYS_STATUS"]
    assert not st.onboard_control_sensors_health & prearm
    assert st.onboard_control_sensors_health & gps
    assert st.battery_remaining == 5
    assert rig.link.latest["BATTERY_STATUS"].battery_remaining in (5, 100)


def test_global_position_and_home_follow_the_ned_frame(rig):
    rig.fleet.step = lambda dt_s: None          # freeze the vehicles where the test puts them
    rig.fleet.pos[0] = [100.0, 50.0, -20.0]
    rig.fleet.vel[0] = [1.0, -2.0, 0.5]
    rig.ticks(10)
    gp = rig.link.latest["GLOBAL_POSITION_INT"]
    cfg = rig.ep.config
    lat = cfg.home_lat_deg + math.degrees(100.0 / EARTH_RADIUS_M)
    lon = cfg.home_lon_deg + math.degrees(50.0 / (EARTH_RADIUS_M * math.cos(math.radians(cfg.home_lat_deg))))
    assert abs(gp.lat - lat * 1e7) <= 1 and abs(gp.lon - lon * 1e7) <= 1
    assert gp.relative_alt == 20_000 and gp.alt == 20_000      # origin at 0 m AMSL (the fake's)
    assert (gp.vx, gp.vy, gp.vz) == (100, -200, 50)
    lp = rig.link.latest["LOCAL_POSITION_NED"]
    assert (lp.x, lp.y, lp.z) == pytest.approx((100.0, 50.0, -20.0))
    home = rig.request("HOME_POSITION")
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)
    assert abs(home.latitude - cfg.home_lat_deg * 1e7) <= 1


# ---------------------------------------------------------------------------- commands

def test_commands_are_acknowledged_and_unknown_ones_unsupported(rig):
    m = rig.link.dialect
    rig.link.send(rig.link.mav.command_long_encode(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0))
    acks = [g for g in rig.exchange() if g.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(31000, m.MAV_RESULT_UNSUPPORTED)]
    assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    assert rig.ep.counters.commands_unsupported == 1


def test_command_int_reaches_the_fleet(rig):
    m = rig.link.dialect
    rig.link.send(rig.link.mav.command_int_encode(1, 1, 0, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [g.result for g in rig.exchange() if g.get_type() == "COMMAND_ACK"] == [m.MAV_RESULT_ACCEPTED]
    assert rig.fleet.armed[0]


def test_autopilot_version_advertises_mavlink2_offboard_and_command_int(rig):
    m = rig.link.dialect
    av = rig.request("AUTOPILOT_VERSION")
    for cap in (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2, m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT):
        assert av.capabilities & cap
    assert av.uid == 1


def test_commands_for_other_systems_are_ignored_and_counted(rig):
    m = rig.link.dialect
    before = len(rig.fleet.commands)
    for target in ((2, 1), (1, 100)):      # another vehicle; another component of this one
        rig.link.send(rig.link.mav.command_long_encode(*target, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    got = rig.exchange()
    assert not [g for g in got if g.get_type() == "COMMAND_ACK"]
    assert len(rig.fleet.commands) == before and not rig.fleet.armed[0]
    assert rig.ep.counters.rx_other_target == 2


def test_offboard_is_refused_without_setpoints_and_accepted_after_them(rig):
    m = rig.link.dialect
    rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0))
    assert [g.result for g in rig.exchange() if g.get_type() == "COMMAND_ACK"] == [m.MAV_RESULT_DENIED]
    rig.link.set_velocity_ned(1.0, 0.0, 0.0)
    rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, OFFBOARD, 0, 0, 0, 0, 0))
    assert [g.result for g in rig.exchange() if g.get_type() == "COMMAND_ACK"] == [m.MAV_RESULT_ACCEPTED]
    assert rig.ep.counters.setpoints_accepted == 1


def test_bad_setpoints_are_refused_by_the_fleet_and_counted(rig):
    for v in ((math.nan, 0.0, 0.0), (math.inf, 0.0, 0.0), (1e6, 0.0, 0.0)):
        rig.link.set_velocity_ned(*v)
    rig.link.send_frame("SET_POSITION_TARGET_LOCAL_NED", 0, 1, 1, 5, 0x9C7, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0)  # frame 5
    rig.exchange()
    assert rig.ep.counters.setpoints_rejected == 4 and rig.ep.counters.setpoints_accepted == 0
    assert math.isinf(rig.fleet.sp_time[0])     # nothing reached the vehicle


# ---------------------------------------------------------------------------- parameters, time sync, ping

def test_parameter_protocol_lists_reads_and_sets(rig):
    m = rig.link.dialect
    rig.link.send(rig.link.mav.param_request_list_encode(1, 1))
    rig.exchange()
    values = [g for g in rig.ticks(3) if g.get_type() == "PARAM_VALUE"]
    names = rig.fleet.param_names()
    assert sorted(v.param_id for v in values) == sorted(names)
    assert {v.param_count for v in values} == {len(names)}
    assert {v.param_type for v in values} == {m.MAV_PARAM_TYPE_REAL32}
    assert rig.param("COM_OF_LOSS_T") == 1.0
    assert rig.param("COM_OF_LOSS_T", 2.5) == 2.5
    assert rig.fleet.params[0]["COM_OF_LOSS_T"] == 2.5
    # refused values keep the old one (and PX4 answers with it)
    assert rig.param("COM_OF_LOSS_T", -3.0) == 2.5
    assert rig.param("COM_OF_LOSS_T", math.nan) == 2.5
    rig.link.send(rig.link.mav.param_request_read_encode(1, 1, b"", 1))
    got = [g for g in rig.exchange() if g.get_type() == "PARAM_VALUE"]
    assert [(g.param_id, g.param_index) for g in got] == [(names[1], 1)]
    rig.link.send(rig.link.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
    assert not [g for g in rig.exchange() if g.get_type() == "PARAM_VALUE"]
    assert rig.ep.counters.params_rejected == 3


def test_int32_parameters_travel_bytewise():
    from hgam_fly.sim.endpoint import int32_to_wire, wire_to_int32

    for v in (0, 1, 3, -7, 2**31 - 1):
        assert wire_to_int32(int32_to_wire(v)) == v
    assert struct.pack("<f", int32_to_wire(3)) == struct.pack("<i", 3)


def test_timesync_and_ping_are_answered(rig):
    rig.ticks(10)
    rig.link.send(rig.link.mav.timesync_encode(0, 123456789))
    rig.link.send(rig.link.mav.ping_encode(42, 7, 0, 0))
    got = {g.get_type(): g for g in rig.exchange()}
    assert got["TIMESYNC"].ts1 == 123456789 and got["TIMESYNC"].tc1 == 200_000_000   # 10 steps = 0.2 s
    assert (got["PING"].seq, got["PING"].time_usec, got["PING"].target_system) == (7, 42, 255)


# ---------------------------------------------------------------------------- bad input

def test_bad_frames_are_dropped_counted_and_the_vehicle_keeps_answering(rig):
    m = rig.link.dialect
    packer = FramePacker(m.MAVLink(None, 255, 190))
    good = packer.pack("PING", 1, 1, 0, 0)
    cases = {
        "rx_bad_crc": good[:-1] + bytes([good[-1] ^ 0xFF]),
        "rx_truncated": good[:-3],
        "rx_bad_prefix": b"\x00\x01hello",
        "rx_unknown_msgid": b"\xfd\x01\x00\x00\x00\xff\xbe\x10\x27\x00\x00\x00\x00",   # id 10000, CRC unchecked
        "rx_malformed": bytes([0xFD, good[1], 0x80]) + good[3:],                     # unknown incompat flag
    }
    for counter, data in cases.items():
        before = getattr(rig.ep.counters, counter)
        rig.link.send_bytes(data)
        rig.exchange()
        assert getattr(rig.ep.counters, counter) == before + 1, counter
    rig.link.send_bytes(b"\x00junk" + good)           # junk before a valid frame: both handled
    assert [g.seq for g in rig.exchange() if g.get_type() == "PING"] == [1]
    assert rig.ep.counters.handler_errors == 0


def test_frames_with_our_own_system_id_are_ignored(rig):
    packer = FramePacker(rig.link.dialect.MAVLink(None, 1, 1))
    rig.link.send_bytes(packer.pack("COMMAND_LONG", 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    rig.exchange()
    assert rig.ep.counters.rx_loopback == 1 and not rig.fleet.armed[0]


# ---------------------------------------------------------------------------- payload and lasers

class _Payload:
    def payload(self, i, time_s):
        from hgam_fly.mission.payload import CHARGING_RECEIVING, MissionPayload, PoiView

        pois = PoiView(ids=np.arange(15), pos=np.stack([np.arange(15.0), np.full(15, 2.0)], 1),
                       remaining=np.linspace(0.1, 1.5, 15))
        return MissionPayload(step=int(time_s / 0.02), pos_xy=(1.0, 2.0), data_collected=3.5, energy_remaining=40.0,
                              energy_charged=5.0, energy_consumed=10.0, charging_state=CHARGING_RECEIVING,
                              charge_partner=1, charge_rate=0.25, pois=pois)

    def shared_state(self, i, time_s):
        from hgam_fly.mission.payload import ROLE_CUAV, ROLE_MUAV, SharedState

        return SharedState(vehicle=i, time_s=time_s, pos=(float(i), 1.0, 2.0), vel_xy=(0.1, 0.0),
                           battery=0.5, role=ROLE_CUAV if i == 1 else ROLE_MUAV)


def test_mission_payload_pois_and_team_states_are_sent():
    from hgam_fly.mission.payload import LaserScan

    ranges = np.array([0.5, 10.0, 100.0, np.inf])
    r = Rig(SimConfig(realtime=False, relay_latency_s=0.04, relay_jitter_s=0.0),
            payload=_Payload(), lasers=lambda i, t: LaserScan(ranges_m=ranges, increment_deg=90.0, max_m=40.0))
    try:
        got = r.ticks(50)
        status = [g for g in got if g.get_type() == "HGAM_MISSION_STATUS"]
        assert status and status[-1].pois_in_view == 15 and status[-1].charge_partner == 2
        assert status[-1].energy_remaining == 40.0 and status[-1].charging_state == 2
        parts = [g for g in got if g.get_type() == "HGAM_POIS_IN_VIEW"][-2:]
        assert [(p.offset, p.count, p.total) for p in parts] == [(0, 12, 15), (12, 3, 15)]
        assert parts[1].poi_id[:4] == [12, 13, 14, 0xFFFF]
        assert parts[1].remaining[2] == pytest.approx(1.5)
        team = [g for g in got if g.get_type() == "HGAM_TEAM_STATE"]
        assert team and {t.mate_system for t in team} == {2}          # vehicle 0 hears only its mate
        assert team[-1].role == 1 and team[-1].x == 1.0
        # relay at 10 Hz with 40 ms latency: the newest state heard is 40 ms old when it arrives
        assert all(t.time_usec % 100_000 == 0 for t in team)
        obst = [g for g in got if g.get_type() == "OBSTACLE_DISTANCE"][-1]
        assert obst.distances[:5] == [50, 1000, 4001, 4001, 0xFFFF] and obst.increment_f == 90.0
    finally:
        r.close()


def test_laser_ranges_become_obstacle_distance_centimetres():
    # worked by hand, max 40 m: 0.5 m -> 50; 0.125 m -> 12.5 -> 12 (half to even); 0.135 m ->
    # 13.500000000000002 -> 14; below zero -> 0; 39.994 m -> 3999; at or past 40 m, inf and NaN ->
    # 4001 (free); then UINT16_MAX up to 72 values
    got = ranges_cm(np.array([0.5, 0.125, 0.135, -2.0, 39.994, 39.996, 40.0, np.inf, -np.inf, np.nan]), 4000)
    assert got[:10] == [50, 12, 14, 0, 3999, 4001, 4001, 4001, 4001, 4001]
    assert got[10:] == [0xFFFF] * 62 and len(ranges_cm(np.zeros(100), 4000)) == 72
    assert ranges_cm(np.zeros((2, 3)), 10) == [0] * 6 + [0xFFFF] * 66       # any shape, flattened


def test_lasers_and_payload_streams_cannot_be_enabled_without_providers(rig):
    m = rig.link.dialect
    for msg_id in (m.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, m.MAVLINK_MSG_ID_HGAM_MISSION_STATUS):
        rig.link.send(rig.link.mav.command_long_encode(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e5,
                                                       0, 0, 0, 0, 0))
        assert [g.result for g in rig.exchange() if g.get_type() == "COMMAND_ACK"] == [m.MAV_RESULT_DENIED]
