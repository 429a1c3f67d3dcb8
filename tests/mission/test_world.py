"""The mission world beside the simulator: scripted flights of the real Fleet, the providers,
the mission payload over real UDP, and hgam-fly sim --profile."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from hgam_fly.cli.sim import add_sim_arguments
from hgam_fly.cli.sim import cmd_vehicles_alone as cmd_sim
from hgam_fly.link.client import VehicleLink
from hgam_fly.link.px4 import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_FRAME_LOCAL_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    PX4_MAIN,
    TYPEMASK_VELOCITY_NED,
)
from hgam_fly.link.tlog import read_tlog
from hgam_fly.mission.payload import CHARGING_GIVING, CHARGING_RECEIVING, ROLE_CUAV, ROLE_MUAV
from hgam_fly.mission.world import MissionWorld
from hgam_fly.sim.fleet import Fleet
from hgam_fly.sim.runner import SimConfig, Simulator, run_sim
from hgam_fly.world.geometry import cast_lasers
from tests.sim.fakes import free_base_port

PERIOD_S = 0.02
NAN3 = np.full(3, np.nan)


def _open_mission(profile, poi_data: float = 0.5) -> MissionWorld:
    """Episode 0 of paper-2m1c without obstacles and with one PoI, under MUAV 0's start, holding ``poi_data``."""
    mission = MissionWorld(profile, episode_seed=0)
    s = mission.env.state
    s.cyl_on[:] = False
    s.box_on[:] = False
    s.poi_on[:] = False
    s.poi_on[0, 0] = True
    s.poi_pos[0, 0] = mission.start_xy[0]
    s.poi_data0[0, 0] = s.poi_data[0, 0] = poi_data
    # MUAV 1 is beyond the sensing radius of that PoI, so MUAV 0 alone collects it
    assert np.hypot(*(mission.start_xy[1] - mission.start_xy[0])) > profile.muav.sensing_radius
    return mission


def _fly(fleet: Fleet, mission: MissionWorld, seconds: float, vel_ned_m_s: np.ndarray | None = None) -> None:
    """Step the fleet and sync the mission every control period, streaming velocity setpoints."""
    for _ in range(round(seconds / PERIOD_S)):
        if vel_ned_m_s is not None:
            for i in range(fleet.n_vehicles):
                assert fleet.set_position_target_local_ned(i, MAV_FRAME_LOCAL_NED, TYPEMASK_VELOCITY_NED, NAN3,
                                                           vel_ned_m_s[i], NAN3, 0.0, 0.0)
        fleet.step(PERIOD_S)
        mission.sync(fleet)


def _offboard(fleet: Fleet, mission: MissionWorld) -> None:
    _fly(fleet, mission, 0.1, np.zeros((fleet.n_vehicles, 3)))
    for i in range(fleet.n_vehicles):
        assert fleet.command_long(i, MAV_CMD_DO_SET_MODE,
                                  (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN["OFFBOARD"], 0)) == MAV_RESULT_ACCEPTED


def _invariants(mission: MissionWorld) -> None:
    s = mission.env.state
    on = s.poi_on[0]
    assert s.collected[0].sum() + s.poi_data[0][on].sum() == pytest.approx(s.poi_data0[0][on].sum(), abs=1e-12)
    np.testing.assert_allclose(s.e_rem[0], s.e_init[0] + s.e_chg[0] - s.e_con[0], atol=1e-9)


def test_a_scripted_flight_collects_the_poi_it_hovers_over(profile):
    mission = _open_mission(profile)
    fleet = Fleet(mission.n_uav, start_ned_m=mission.start_ned_m(), geofence_ned_m=mission.geofence_ned_m)
    np.testing.assert_allclose(fleet.pos_ned_m[:, :2], mission.start_ned_m()[:, :2])
    mission.sync(fleet)                                      # t = 0: the mission starts
    for i in range(fleet.n_vehicles):
        assert fleet.command_long(i, MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)) == MAV_RESULT_ACCEPTED
        assert fleet.command_long(i, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, 5.0)) == 0
    _fly(fleet, mission, 6.0)                                # climb to 5 m, straight up over the PoI
    assert mission.step == 12                                # 6 s of 0.5 s steps
    s = mission.env.state
    # 0.2 per step: 0.2 + 0.2 + 0.1, all by MUAV 0
    assert s.collected[0, 0] == pytest.approx(0.5) and s.collected[0, 1] == 0.0 and s.poi_data[0, 0] == 0.0
    assert mission.alt[0] == pytest.approx(5.0 / mission.unit_m, abs=0.05)
    _invariants(mission)

    _offboard(fleet, mission)
    start_ne = fleet.pos_ned_m[0, :2].copy()
    e_con0 = s.e_con[0, 0]
    vel = np.zeros((3, 3))
    vel[0] = (5.0, 0.0, 0.0)                                 # MUAV 0 flies north at 5 m/s
    _fly(fleet, mission, 3.9, vel)
    _fly(fleet, mission, 3.0, np.zeros((3, 3)))              # and stops
    assert mission.step == math.floor(fleet.time_s / 0.5 + 1e-9)
    flown_units = np.hypot(*(fleet.pos_ned_m[0, :2] - start_ne)) / mission.unit_m
    assert flown_units == pytest.approx(1.0, rel=0.2)
    # movement energy: kappa per unit of horizontal path; a straight flight's path is its displacement
    assert s.e_con[0, 0] - e_con0 == pytest.approx(profile.energy.kappa * flown_units, rel=0.02)
    np.testing.assert_allclose(s.pos[0], mission.scale.from_ned_m(fleet.pos_ned_m)[0], atol=0.02)
    _invariants(mission)
    assert not mission.episode_done and mission.record is None
    assert mission.metrics["C"] == pytest.approx(1.0)       # the only PoI is empty


def test_providers_report_the_poi_in_view_the_charging_and_the_lasers_in_metres(profile):
    mission = _open_mission(profile)
    fleet = Fleet(mission.n_uav, start_ned_m=mission.start_ned_m(airborne=True),
                  geofence_ned_m=mission.geofence_ned_m)      # hovering on their layers, in Hold
    payload, lasers = mission.payload_provider(), mission.laser_provider()
    assert payload.payload(0, 0.0) is None and lasers(0, 0.0) is None      # nothing before the mission starts
    mission.sync(fleet)
    p = payload.payload(0, 0.0)
    assert p.role == ROLE_MUAV and p.step == 0 and p.energy_remaining == profile.energy.battery_max
    assert p.pois.ids.tolist() == [0] and p.pois.remaining.tolist() == [0.5]
    np.testing.assert_allclose(p.pois.pos[0], mission.start_xy[0])
    _fly(fleet, mission, 0.5)                                 # one world step of hover
    p, c = payload.payload(0, 0.5), payload.payload(2, 0.5)
    assert p.step == 1 and p.pois.remaining.tolist() == [pytest.approx(0.3)]
    assert p.data_collected == pytest.approx(0.2)
    s, out = mission.env.state, mission.env.out
    assert p.energy_consumed == pytest.approx(profile.energy.beta * 0.2, abs=1e-4)   # hover flies (almost) nothing
    assert c.role == ROLE_CUAV and math.isnan(c.energy_remaining) and len(c.pois) == 0
    target = int(out.target[0, 0])                            # the CUAV starts within charging range of a MUAV
    assert target >= 0 and c.charging_state == CHARGING_GIVING and c.charge_partner == target
    assert c.charge_rate == pytest.approx(out.stored[0, 0])
    got = payload.payload(target, 0.5)
    assert got.charging_state == CHARGING_RECEIVING and got.charge_partner == 2
    assert got.energy_charged == pytest.approx(s.e_chg[0, target])
    shared = payload.shared_state(1, 0.5)
    assert shared.battery == pytest.approx(s.e_rem[0, 1] / profile.energy.battery_max)
    assert shared.pos[2] == pytest.approx(mission.altitudes[1], abs=1e-3) and shared.alive

    scan = lasers(0, 0.5)
    x, y = mission.pos_xy[0]
    unit = mission.unit_m
    assert scan.increment_deg == 22.5 and scan.angle_offset_deg == 90.0 and scan.max_m == 4.0 * unit
    # entry j points 90 + 22.5 j degrees clockwise from north: 0 east, 4 south, 8 west, 12 north
    assert scan.ranges_m[4] == pytest.approx(y * unit) and scan.ranges_m[8] == pytest.approx(x * unit)
    assert scan.ranges_m[0] == scan.ranges_m[12] == scan.max_m          # the far walls are out of view
    # the world's laser kernel at the vehicle's position (counter-clockwise from east), reordered
    world = np.zeros(16)
    rules = mission.env.world.rules
    cast_lasers(float(x), float(y), mission.env.world.dirs, s.cyl[0], s.cyl_on[0], s.box[0], s.box_on[0],
                rules.width, rules.height, rules.laser_range, world)
    np.testing.assert_allclose(scan.ranges_m, world[(-np.arange(16)) % 16] * unit, atol=1e-9)


def test_shadow_updates_catch_up_and_charge_the_path_once(profile):
    mission = _open_mission(profile, poi_data=0.0)
    mission.env.state.poi_on[:] = False
    start = mission.start_ned_m(airborne=True)
    mission.update(10.0, start)                               # the mission clock starts at 10 s
    moved = start.copy()
    moved[0, 0] += 8.0                                        # 8 m north = 0.4 units
    assert mission.update(11.6, moved) == 3                   # 1.6 s late: three steps at once
    np.testing.assert_allclose(mission.env.state.e_con[0], [profile.energy.kappa * 0.4, 0.0], atol=1e-12)
    assert mission.update(11.9, moved) == 0 and mission.step == 3


def test_flying_into_a_wall_ends_the_episode(profile):
    mission = _open_mission(profile)
    fleet = Fleet(mission.n_uav, start_ned_m=mission.start_ned_m(airborne=True),
                  geofence_ned_m=mission.geofence_ned_m)
    mission.sync(fleet)
    _offboard(fleet, mission)
    vel = np.zeros((3, 3))
    vel[0] = (0.0, -5.0, 0.0)                                 # MUAV 0 west, at the x = 0 wall
    for _ in range(20):
        _fly(fleet, mission, 0.5, vel)
        if mission.episode_done:
            break
    assert mission.episode_done and mission.record is not None and mission.record.cause == "collision"
    assert mission.env.state.pos[0, 0, 0] <= profile.uav.radius
    assert not mission.payload(0).alive and mission.payload(1).alive
    steps = mission.step
    _fly(fleet, mission, 1.0, vel)
    assert mission.step == steps                              # the world is frozen
    assert "collision" in mission.outcome().summary()


def test_the_mission_payload_arrives_over_udp(profile):
    mission = MissionWorld(profile, episode_seed=0)
    fleet = Fleet(mission.n_uav, start_ned_m=mission.start_ned_m(), geofence_ned_m=mission.geofence_ned_m)
    base = free_base_port(3)
    cfg = SimConfig(realtime=True, base_port=base, bind_base_port=base + 2000)
    with Simulator(fleet, cfg, mission=mission) as sim, VehicleLink(base) as link:
        thread = sim.start_background(max_wall_s=10.0)
        try:
            link.wait_heartbeat(5.0)
            status = link.wait_message("HGAM_MISSION_STATUS", 3.0)
            assert status.role == ROLE_MUAV and status.alive == 1
            assert status.energy_remaining == pytest.approx(profile.energy.battery_max, abs=1.0)
            assert (status.x, status.y) == pytest.approx(tuple(mission.start_xy[0]), abs=1e-4)
            view = link.wait_message("HGAM_POIS_IN_VIEW", 3.0, include_pending=True)   # sent with the status
            assert view.total == status.pois_in_view > 0 and view.count == min(view.total, 12)
            assert view.poi_id[0] in mission.pois_in_view(0).ids.tolist()
            mate = link.wait_message("HGAM_TEAM_STATE", 3.0)
            assert mate.mate_system in (2, 3)
            lidar = link.wait_message("OBSTACLE_DISTANCE", 3.0)
            assert lidar.increment_f == 22.5 and lidar.max_distance == 8000     # cm: 4 units of 20 m
        finally:
            sim.stop()
            thread.join(10.0)
    assert sim.result.mission.steps == math.floor(sim.result.sim_time_s / mission.step_s + 1e-9)


def test_run_sim_and_cmd_sim_with_a_profile(tmp_path, capsys):
    base = free_base_port(3)
    report = run_sim(profile="paper-2m1c", episode_seed=0, base_port=base, bind_base_port=base + 2000,
                     duration_s=0.6, tlog_dir=tmp_path / "a")
    assert report.mission.steps == 1 and not report.mission.ended and set(report.mission.metrics) >= {"C", "F"}
    mission = MissionWorld("paper-2m1c", 0)
    first = next(m for _, m in read_tlog(report.tlogs[1]) if m.get_type() == "LOCAL_POSITION_NED")
    assert (first.x, first.y) == pytest.approx(tuple(mission.start_ned_m()[1, :2]), abs=1e-3)
    assert "mission paper-2m1c" in report.summary()

    parser = argparse.ArgumentParser()
    add_sim_arguments(parser)
    args = parser.parse_args(["--no-agents", "--uavs", "2m1c", "--profile", "paper-2m1c", "--episode-seed", "3",
                              "--duration", "0.6", "--tlog-dir", str(tmp_path / "b"),
                              "--base-port", str(base), "--bind-base-port", str(base + 2000)])
    assert cmd_sim(args) == 0
    err = capsys.readouterr().err
    assert "episode seed 3" in err and "omega" in err and "upsilon" in err and "altitude layers" in err


def test_with_on_station_the_mission_clock_waits_for_the_whole_team_on_its_layers(profile):
    mission = MissionWorld(profile, episode_seed=0, on_station_m=0.8)
    ground, layers = mission.start_ned_m(), mission.start_ned_m(airborne=True)   # layers 20, 35, 50 m
    still = np.zeros_like(ground)
    assert mission.payload_provider().shared_state(0, 0.0) is None   # before the first sync: nothing known
    assert mission.update(0.0, ground, still) == 0 and mission.started_s is None
    climbing = layers.copy()
    climbing[2, 2] = -(50.0 - 0.9)                 # the CUAV 0.9 m below its layer: not yet
    assert mission.update(10.0, climbing, still) == 0 and mission.started_s is None
    provider = mission.payload_provider()
    assert provider.payload(0, 10.0) is None                        # no mission payload before the start
    mate = provider.shared_state(2, 10.0)                           # but the team radio runs: mates are known
    assert mate.pos[2] == pytest.approx(2.5 - 0.9 / 20.0) and mate.alive and mate.battery == 1.0
    assert provider.shared_state(0, 10.0).energy_remaining == profile.energy.battery_max
    climbing[2, 2] = -(50.0 - 0.7)                 # within 0.8 m: the mission starts here, at 12 s
    assert mission.update(12.0, climbing, still) == 0 and mission.started_s == 12.0
    assert mission.update(12.0 + 2.5 * mission.step_s, climbing, still) == 2   # steps count from 12 s
    assert mission.step == 2


def test_with_on_station_the_mission_starts_at_the_deadline_anyway(profile):
    mission = MissionWorld(profile, episode_seed=0, on_station_m=0.8, start_deadline_s=30.0)
    ground = mission.start_ned_m()
    mission.update(5.0, ground, np.zeros_like(ground))
    mission.update(34.0, ground, np.zeros_like(ground))
    assert mission.started_s is None
    mission.update(35.0, ground, np.zeros_like(ground))     # 30 s after the first sync: a vehicle never climbed
    assert mission.started_s == 35.0


@pytest.mark.parametrize("push", [True, False])
def test_each_new_step_is_pushed_whole_lasers_and_pois_before_its_status(profile, tmp_path, push):
    """With push_mission_step, every mission step's OBSTACLE_DISTANCE and HGAM_POIS_IN_VIEW go out
    with its HGAM_MISSION_STATUS, one stamp, the status last; without it, only the streams."""
    mission = MissionWorld(profile, episode_seed=0)
    fleet = Fleet(mission.n_uav, start_ned_m=mission.start_ned_m(), geofence_ned_m=mission.geofence_ned_m)
    base = free_base_port(3)
    cfg = SimConfig(realtime=False, period_s=PERIOD_S, base_port=base, bind_base_port=base + 2000,
                    tlog_dir=tmp_path, push_mission_step=push)
    with Simulator(fleet, cfg, mission=mission) as sim:
        sim.start()
        for _ in range(round(2.0 / PERIOD_S)):          # 2 s: mission steps 0..4 (0.5 s each)
            sim.tick()
        paths = [t.path for t in sim.tlogs]
    assert mission.step == 4
    msgs = [m for _, m in read_tlog(paths[0]) if m.get_type() in
            ("OBSTACLE_DISTANCE", "HGAM_POIS_IN_VIEW", "HGAM_MISSION_STATUS")]
    first = {}
    for k, m in enumerate(msgs):
        if m.get_type() == "HGAM_MISSION_STATUS":
            first.setdefault(m.step, k)
    assert sorted(first) == [0, 1, 2, 3, 4]
    for step, k in first.items():
        stamp = msgs[k].time_usec
        before = [m.get_type() for m in msgs[max(k - 2, 0):k] if m.time_usec == stamp]
        # (the periodic streams go in DEFAULT_STREAM_HZ order, status before PoIs: never this sequence)
        assert (before == ["OBSTACLE_DISTANCE", "HGAM_POIS_IN_VIEW"]) == push, (step, before)


def test_the_team_radio_is_silent_while_a_link_dropout_lasts():
    from hgam_fly.profile import _revalidate, load_profile

    prof = _revalidate(load_profile("paper-2m1c"), {"events": ({"kind": "link_dropout", "step": 3, "duration": 2},)})
    mission = MissionWorld(prof, episode_seed=0)
    provider = mission.payload_provider()
    mission.begin(0.0, mission.start_xy)
    sent = []
    for _ in range(7):
        mission.advance(mission.start_xy, np.zeros(mission.n_uav))
        sent.append((mission.step, provider.shared_state(0, 0.0) is not None, mission.link_silent))
    # the dropout's steps 3 and 4: nothing leaves a vehicle; before and after, its state does
    assert sent == [(1, True, False), (2, True, False), (3, False, True), (4, False, True), (5, True, False),
                    (6, True, False), (7, True, False)]
