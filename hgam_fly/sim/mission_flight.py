"""The pre-planned mission flown as an operator flies it: uploaded to every autopilot, flown in AUTO.MISSION.

    result = fly_autopilot_missions("paper-2m1c", seed=0)      # a TeamResult, as fly_mission's
    print(result.summary())

No agent runs. A ground station (:class:`MissionOperator`, one :class:`~hgam_fly.link.client.VehicleLink`
per vehicle) uploads each vehicle's mission (:func:`~hgam_fly.baselines.planner.autopilot.autopilot_missions`)
over the MAVLink mission protocol, arms every vehicle and takes it off to its altitude layer
(MAV_CMD_NAV_TAKEOFF), and once every vehicle holds its layer starts all the missions in the same
step (MAV_CMD_MISSION_START). From then on the autopilots fly alone; the operator only answers the
lockstep clock (HGAM_LOCKSTEP), as any lockstep client does. The mission world beside the
vehicles scores the flight exactly as it scores the agents' (its clock starts once every vehicle
is on its layer).
"""

from __future__ import annotations

import math
import select
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from hgam_fly.errors import LinkError, SimError
from hgam_fly.jsonio import write_json
from hgam_fly.link.client import VehicleLink
from hgam_fly.link.mission_client import upload_mission
from hgam_fly.link.px4 import MAV_CMD_MISSION_START, MAV_CMD_NAV_TAKEOFF, mode_name
from hgam_fly.sim.runner import DEFAULT_TLOG_DIR, SimConfig, Simulator, make_fleet

PLANNER_MISSION = "planner-mission"
FLY_PERIOD_S = 0.05


@dataclass
class OperatorReport:
    uploaded: list[int] = field(default_factory=list)     # items per vehicle
    started_at_step: int = -1                             # the lockstep step the missions started in
    steps_answered: int = 0
    wall_s: float = 0.0


class MissionOperator:
    """The ground station of :func:`fly_autopilot_missions` (see the module docstring)."""

    def __init__(self, ports: list[int], missions: list, *, origin_alt_amsl_m: float = 0.0,
                 on_station_m: float = 0.8) -> None:
        if len(ports) != len(missions):
            raise SimError(f"{len(missions)} missions for {len(ports)} vehicles.")
        self.links = [VehicleLink(port, target_system=i + 1) for i, port in enumerate(ports)]
        self.missions = missions
        self.origin_alt = float(origin_alt_amsl_m)
        self.on_station_m = float(on_station_m)
        self.report = OperatorReport()
        self._answered = [-1] * len(self.links)

    def close(self) -> None:
        for link in self.links:
            link.close()

    def run(self, done: Callable[[], bool], max_wall_s: float = 900.0) -> OperatorReport:
        """Upload, take off, start together, then answer the clock until ``done()``."""
        t0 = time.perf_counter()
        for link in self.links:
            link.wait_heartbeat(10.0)
        for link, mission in zip(self.links, self.missions, strict=True):
            upload_mission(link, list(mission.items))
            self.report.uploaded.append(len(mission.items))
        for link, mission in zip(self.links, self.missions, strict=True):
            link.arm()
            link.command_long(MAV_CMD_NAV_TAKEOFF, [-1.0, 0.0, 0.0, math.nan, math.nan, math.nan,
                                                    self.origin_alt + mission.altitude_m])
        started = False
        socks = [link.sock for link in self.links]
        while not done() and time.perf_counter() - t0 < max_wall_s:
            if not started and self._on_station():
                for link in self.links:
                    link.command_long(MAV_CMD_MISSION_START, [0.0, 0.0])
                started = True
                self.report.started_at_step = max(self._answered)
            readable, _, _ = select.select(socks, [], [], 0.05)
            for sock in readable:
                v = socks.index(sock)
                for msg in self.links[v].pump(0.0):
                    if msg.get_type() == "HGAM_LOCKSTEP" and msg.step > self._answered[v]:
                        self._answered[v] = int(msg.step)
                        self.links[v].lockstep_done(int(msg.step))
                        self.report.steps_answered += 1
        self.report.wall_s = time.perf_counter() - t0
        return self.report

    def _on_station(self) -> bool:
        for link, mission in zip(self.links, self.missions, strict=True):
            pos = link.latest.get("LOCAL_POSITION_NED")
            if pos is None or abs(-pos.z - mission.altitude_m) > self.on_station_m:
                return False
        return True


def read_vehicle_plans(folder: str | Path, n_vehicles: int) -> list:
    """The missions in ``folder/vehicle-<sysid>.plan`` for vehicles 1..n, each with its layer (the
    take-off item's altitude, else the first waypoint's)."""
    from hgam_fly.baselines.planner.autopilot import AutopilotMission
    from hgam_fly.errors import PlanFileError
    from hgam_fly.link.px4 import MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT
    from hgam_fly.link.qgc_plan import read_plan

    out = []
    for i in range(n_vehicles):
        path = Path(folder) / f"vehicle-{i + 1}.plan"
        if not path.is_file():
            raise PlanFileError(f"{path} is missing: a team of {n_vehicles} needs vehicle-1.plan .. "
                                f"vehicle-{n_vehicles}.plan (hgam-fly plan --out {folder} writes them).")
        items = read_plan(path)
        alts = [it.z for it in items if it.command in (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT)]
        if not alts:
            raise PlanFileError(f"{path}: no take-off or waypoint gives the vehicle's altitude.")
        out.append(AutopilotMission(i, "muav", tuple(items), float(alts[0]), math.nan, (math.nan,) * 3))
    return out


def fly_autopilot_missions(profile: str | Path = "paper-2m1c", seed: int = 0, lockstep: bool = True, *,
                           tlog_dir: str | Path = DEFAULT_TLOG_DIR, world: str = "paper", airframe: str = "sih-quad",
                           max_wall_s: float = 900.0, progress: Callable[[Simulator], None] | None = None,
                           progress_every_s: float = 1.0, base_port: int | None = None,
                           bind_base_port: int | None = None, plan_dir: str | Path | None = None):
    """Fly episode ``seed`` of ``profile`` as uploaded autopilot missions; a :class:`TeamResult`.

    ``plan_dir``: fly the QGroundControl files ``vehicle-<sysid>.plan`` there (``hgam-fly plan``
    writes them; any other plan with a take-off or a first waypoint giving each vehicle's layer)
    instead of planning the episode here."""
    import threading

    from hgam_fly.baselines.planner.autopilot import AutopilotMissionMaker
    from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
    from hgam_fly.link.tlog import new_run_dir
    from hgam_fly.mission.world import MissionWorld
    from hgam_fly.sim.team import TeamResult

    wall0 = time.perf_counter()
    scale = load_world_scale(world)
    mission = MissionWorld(profile, seed, world=scale,
                           on_station_m=float(load_airframe(airframe).autopilot.NAV_MC_ALT_RAD))
    if plan_dir is None:
        missions = AutopilotMissionMaker(mission.profile, scale).missions(mission.env.state, mission.altitudes)
    else:
        missions = read_vehicle_plans(plan_dir, mission.n_uav)
    run_dir = new_run_dir(tlog_dir)
    origin = scale.origin
    cfg = SimConfig(realtime=not lockstep, period_s=FLY_PERIOD_S if lockstep else None, seed=seed,
                    base_port=base_port, bind_base_port=bind_base_port, tlog_dir=run_dir,
                    geo_origin_deg=(origin.lat_deg, origin.lon_deg))
    fleet = make_fleet(str(mission.profile.team), airframe=airframe, world=world, starts_ned_m=mission.start_ned_m(),
                       geofence_ned_m=mission.geofence_ned_m)
    operator = None
    with Simulator(fleet, cfg, mission=mission) as sim:
        operator = MissionOperator([ep.remote[1] for ep in sim.endpoints], missions,
                                   origin_alt_amsl_m=origin.alt_amsl_m)
        t_fly = time.perf_counter()
        thread = sim.start_background(max_wall_s=max_wall_s)
        stop_progress = threading.Event()

        def report_progress() -> None:
            while not stop_progress.wait(progress_every_s):
                progress(sim)
        ticker = threading.Thread(target=report_progress, daemon=True) if progress is not None else None
        if ticker is not None:
            ticker.start()
        try:
            operator.run(lambda: not thread.is_alive(), max_wall_s=max_wall_s)
        except LinkError as err:
            raise SimError(f"the mission operator failed: {err}") from err
        finally:
            stop_progress.set()
            sim.stop()
            thread.join(10.0)
            operator.close()
        flight_wall = time.perf_counter() - t_fly
    report = sim.result
    if report is None:
        raise SimError(f"the simulator thread did not finish; see the logs in {run_dir}.")
    outcome = report.mission
    final = []
    for i in range(mission.n_uav):
        snap = sim.fleet.snapshot(i)
        final.append({"mode": mode_name(snap.main_mode, snap.sub_mode), "armed": bool(snap.armed),
                      "failsafe": snap.failsafe, "pos_ned_m": snap.pos_ned_m.tolist(), "alive": mission.alive(i)})
    result = TeamResult(
        metrics=dict(outcome.metrics), steps=outcome.steps, max_steps=outcome.max_steps, ended=outcome.ended,
        cause=outcome.cause, wall_s=time.perf_counter() - wall0, flight_wall_s=flight_wall,
        sim_time_s=report.sim_time_s, lockstep_timeouts=report.lockstep_timeouts, tlogs=list(report.tlogs),
        run_dir=run_dir, sim=report, trace=mission.trace(PLANNER_MISSION), final_vehicles=final)
    write_json(run_dir / "metrics.json", {
        "profile": str(profile), "policy": PLANNER_MISSION, "seed": seed, "lockstep": lockstep,
        "steps": result.steps, "cause": result.cause, "metrics": result.metrics, "wall_s": result.wall_s,
        "flight_wall_s": flight_wall, "sim_time_s": result.sim_time_s, "lockstep_timeouts": result.lockstep_timeouts,
        "items": operator.report.uploaded, "started_at_step": operator.report.started_at_step,
        "final_vehicles": final})
    return result
