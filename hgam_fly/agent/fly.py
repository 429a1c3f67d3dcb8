"""``hgam-fly fly``: the agent against an external autopilot (PX4 SITL or a real vehicle), the
mission world running in shadow mode inside the agent.

    agent = FlyAgent(FlyConfig(connect="udpin://0.0.0.0:14540", index=0, profile="paper-2m1c", arm=True))
    report = agent.run()                 # as Agent.run: start-up, the mission, Hold and Land
    agent.shadow.outcome()               # the shadow mission's steps, end and five metrics

What differs from the agent beside our simulator (:class:`~hgam_fly.agent.agent.Agent`):

- **Shadow mission.** An external autopilot carries no mission payload, so the agent builds
  the profile's mission world itself (:class:`~hgam_fly.mission.world.MissionWorld`, episode
  ``episode_seed``): virtual PoIs, obstacles, walls and mission energy. The vehicle's own
  position comes from LOCAL_POSITION_NED; team mates from HGAM_TEAM_STATE when such reports
  reach this link (each predicted to now by its Kalman filter); a mate never heard of when
  the mission starts is out of the shadow world for the whole mission, as if lost. Every
  control period syncs the world (:meth:`MissionWorld.update`, which steps it every ``step_s``
  of vehicle time) and each new step hands the world's payload and laser scan to the
  perception. The vehicle's own HGAM_MISSION_STATUS, HGAM_POIS_IN_VIEW and OBSTACLE_DISTANCE
  are ignored: the obstacles are virtual, so are the lasers that see them.
- **Where.** ``anchor="start"`` (default): when the mission starts, the vehicle's horizontal
  position is taken to be its UAV's start position in the layout (the local NED frame is
  shifted by the difference; altitude stays relative to home). ``anchor="origin"``: the
  vehicle's local NED origin already is the world's origin corner (our simulator started with
  ``--profile``).
- **When.** The shadow mission starts when the vehicle reaches its altitude layer in OFFBOARD
  (with ``dry_run``: at the first control period with a position); ``max_steps`` count from there.
- **Arming.** Without ``arm`` the agent arms nothing: a vehicle that is disarmed, or armed but
  on the ground, is refused with an :class:`~hgam_fly.agent.agent.AgentError` that names
  ``--arm``, before anything is sent to it. A vehicle armed and in the air (EXTENDED_SYS_STATE
  says so, or it is above MIS_TAKEOFF_ALT - NAV_MC_ALT_RAD) is flown from where it is:
  setpoints streaming -> OFFBOARD -> its altitude layer -> the mission.
- **Hands off.** Once the mission flies, a mode other than OFFBOARD means the pilot (or the
  autopilot's own failsafe) took over: unlike the agent beside our simulator, which asks for
  OFFBOARD again, this one stops at once and sends nothing more, not even Hold or Land.
- **Dry run.** ``dry_run``: nothing that changes the vehicle is sent (no command, mode change,
  setpoint or stream-rate change; parameter reads only; in lockstep each step is answered with
  HGAM_LOCKSTEP, which our simulator's clock reads, not the vehicle). The agent perceives,
  decides and certifies every step from the telemetry as it is and logs the setpoint it would
  have sent. It ends at the shadow mission's end, at ``max_wall_s`` or on Ctrl-C.

Every run writes to ``run_dir``: ``setpoints.csv`` (one row per decision: vehicle time, step,
mission position, the velocity the policy asked for, the certified setpoint, whether it was
sent, the safety filter's change), ``agent.json`` (the :class:`~hgam_fly.agent.agent.AgentReport`)
and ``shadow.json`` (the shadow mission's outcome and metrics).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgam_fly.agent.agent import Agent, AgentConfig, AgentError, AgentReport, _Stop
from hgam_fly.jsonio import write_json
from hgam_fly.link.px4 import LANDED_IN_AIR, PX4_MAIN, mode_name
from hgam_fly.mission.world import MissionWorld

ANCHORS = ("start", "origin")
DEFAULT_FLY_DIR = Path("runs") / "fly"
SETPOINT_COLUMNS = ("time_s", "step", "x", "y", "alt_m", "policy_vn_m_s", "policy_ve_m_s", "vn_m_s", "ve_m_s",
                    "z_ned_m", "sent", "intervened", "change_m_s")
# what the agent takes from an external vehicle; the mission payload and lasers come from the shadow world
_FROM_VEHICLE = ("LOCAL_POSITION_NED", "HGAM_TEAM_STATE")


@dataclass
class FlyConfig(AgentConfig):
    """An :class:`AgentConfig` plus what flying an external autopilot needs (module docstring)."""

    arm: bool = False                 # allowed to arm and take off
    dry_run: bool = False             # send nothing that changes the vehicle; log the setpoints
    episode_seed: int = 0             # which layout of PoIs and obstacles the shadow world holds
    anchor: str = "start"             # "start" | "origin": how the vehicle's NED maps onto the world
    run_dir: Path | None = None       # None: a fresh folder under runs/fly
    # a team of external autopilots (hgam_fly.agent.teamlink): the mates over a team link
    team_link: str | None = None      # None: alone (mates only as the vehicle's link reports them)
    team_key: Path | None = None      # signing key file for the team link
    team_wait_s: float = 0.6          # vehicle seconds to wait for the mates' records of a step
    team_lost_after: int = 4          # mission steps without a mate's record after which it is lost
    team_loss: float = 0.0            # emulated loss on the team link (tests, benchmarks)
    team_latency_s: float = 0.0       # emulated latency on the team link, vehicle seconds
    team_same_clock: bool | None = None   # the members share one vehicle clock (None: in lockstep)


class FlyAgent(Agent):
    """The agent for an external autopilot, with a shadow mission world (module docstring)."""

    def __init__(self, config: FlyConfig):
        if config.anchor not in ANCHORS:
            raise AgentError(f"--anchor {config.anchor!r} is not one of {', '.join(ANCHORS)}: 'start' takes the "
                             "vehicle's position at the mission start as its UAV's start position, 'origin' takes "
                             "its local NED origin as the world's origin corner.")
        if config.dry_run and config.arm:
            raise AgentError("--dry-run sends nothing to the vehicle, so it cannot --arm it; give one of the two.")
        super().__init__(config)
        self.config: FlyConfig = config
        self.sends_commands = not config.dry_run
        self.shadow = MissionWorld(self.profile, config.episode_seed, world=self.scale)
        if config.run_dir is None:
            from hgam_fly.link.tlog import new_run_dir

            config.run_dir = new_run_dir(DEFAULT_FLY_DIR)
        self.run_dir = Path(config.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if config.report_path is None:
            config.report_path = self.run_dir / "agent.json"
        self._csv_file: Any = None
        self._csv: Any = None
        self.absent: list[int] = []           # mates out of the shadow world (never heard of at its start)
        self.sent_setpoints = 0
        self.taken_over = ""                  # the mode the vehicle was switched to, if someone took over

    # ------------------------------------------------------------------ running

    def run(self) -> AgentReport:
        self._csv_file = open(self.run_dir / "setpoints.csv", "w", newline="")   # closed in the finally below
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(SETPOINT_COLUMNS)
        try:
            return super().run()
        finally:
            self._csv_file.close()
            out = self.shadow.outcome()
            write_json(self.run_dir / "shadow.json", (
                {"profile": out.profile, "episode_seed": out.episode_seed, "steps": out.steps,
                 "max_steps": out.max_steps, "ended": out.ended, "cause": out.cause, "metrics": out.metrics,
                 "started_at_s": self.shadow.started_s, "anchor": self.config.anchor,
                 "ned_offset_m": self.perception.ned_offset_m.tolist(), "absent_mates": self.absent,
                 "dry_run": self.config.dry_run, "setpoints_sent": self.sent_setpoints,
                 "taken_over_by": self.taken_over or None}))

    def _perceive(self, msg: Any) -> None:
        if msg.get_type() in _FROM_VEHICLE:
            self.perception.handle(msg)

    # ------------------------------------------------------------------ start-up

    def _in_air(self) -> bool:
        ext = self.link.latest.get("EXTENDED_SYS_STATE")
        if ext is not None and ext.landed_state == LANDED_IN_AIR:
            return True
        return self._alt_m() >= self.takeoff_alt_m - self.alt_radius_m

    def _phase_connect(self, now_s: float) -> None:
        if self._hb is None or not self.perception.has_position:
            return
        if self.config.dry_run:
            self._start_shadow(now_s)
            self._enter("mission", now_s)
            return
        if not self.config.arm:
            self._refuse_unless_flying()
        super()._phase_connect(now_s)

    def _refuse_unless_flying(self) -> None:
        link, sysid = self.link, self.sysid
        if not link.armed:
            raise AgentError(
                f"system {sysid} is disarmed, and hgam-fly fly arms a vehicle only when told to: pass --arm to let "
                "it arm, take off and fly the mission, or --dry-run to compute and log the setpoints without "
                "sending anything. Nothing was sent to the vehicle.")
        if not self._in_air():
            raise AgentError(
                f"system {sysid} is armed but on the ground ({self._alt_m():.1f} m up); taking off needs --arm "
                "(or fly it into the air first, or use --dry-run). Nothing was sent to the vehicle.")

    def _keep_offboard(self, now_s: float) -> None:
        if self.config.dry_run:
            return
        main, sub = self._mode
        if main != PX4_MAIN["OFFBOARD"]:
            self.taken_over = mode_name(main, sub)
            self.cmd_ne_m_s[:] = 0.0
            raise _Stop(f"the vehicle left OFFBOARD for {self.taken_over}: the pilot or a failsafe took over, "
                        "so the agent stops and sends nothing more")

    # ------------------------------------------------------------------ the shadow mission

    def _start_shadow(self, now_s: float) -> None:
        per, w = self.perception, self.shadow
        if self.config.anchor == "start":
            start = w.start_ned_m()[self.config.index]
            per.ned_offset_m[:2] = start[:2] - per.pos_ned_m[:2]
        per.pos[:], per.alt = w.scale.from_ned_m(per.pos_ned_m + per.ned_offset_m)
        s = w.env.state
        for j in range(w.n_uav):
            if j != self.config.index and not (per.tracker.known[j] and per.mates_ok[j]):
                s.alive[0, j] = False       # never heard of: out of this shadow world, as if lost
                s.vel[0, j] = 0.0
                self.absent.append(j)
        self._sync_shadow(now_s)

    def _sync_shadow(self, now_s: float) -> None:
        """Positions (U, 3) NED metres in the world's frame: own from telemetry, mates predicted."""
        per, w = self.perception, self.shadow
        pos_xy, vel_xy = per.tracker.predict(now_s)
        pos_xy = np.where(per.tracker.known[:, None], pos_xy, w.start_xy)
        ned = w.scale.to_ned_m(pos_xy, per.mates_alt)
        vel = np.zeros_like(ned)
        vel[:, 0], vel[:, 1] = vel_xy[:, 1] * self.unit_m, vel_xy[:, 0] * self.unit_m
        i = self.config.index
        ned[i] = per.pos_ned_m + per.ned_offset_m
        vel[i] = per.vel_ned_m_s
        w.update(now_s, ned, vel)

    def _poll_mission(self, now_s: float) -> int | None:
        w = self.shadow
        if w.started_s is None:
            self._start_shadow(now_s)
        else:
            self._sync_shadow(now_s)
        return self._shadow_step(now_s, w.step)

    def _shadow_step(self, now_s: float, step: int) -> int | None:
        """After the shadow world has moved: stop at its end; on a new step hand the world's payload
        and laser scan to the perception and return the step; else None."""
        w = self.shadow
        if w.episode_done:
            self.report.last_mission_step = w.step
            self.cmd_ne_m_s[:] = 0.0
            self._enter("ended", now_s)
            cause = w.record.cause if w.record is not None else ""
            raise _Stop("mission ended" if cause == "time limit" else f"the shadow mission ended ({cause})")
        if step <= self.report.last_mission_step:
            return None
        i = self.config.index
        self.perception.take_payload(w.payload(i))
        self.perception.take_laser_scan(w.laser_scan(i), now_s)
        return step

    def _on_decision(self, now_s: float, step: int) -> None:
        per, info = self.perception, self.last_info
        sent = self.sends_commands and self.phase == "mission"
        self._csv.writerow([
            f"{now_s:.3f}", step, f"{per.pos[0]:.4f}", f"{per.pos[1]:.4f}", f"{self._alt_m():.2f}",
            f"{self.policy_ne_m_s[0]:.3f}", f"{self.policy_ne_m_s[1]:.3f}", f"{self.cmd_ne_m_s[0]:.3f}",
            f"{self.cmd_ne_m_s[1]:.3f}", f"{-self.layer_m:.2f}", int(sent), int(bool(info.get("intervened", False))),
            f"{float(info.get('change', 0.0)):.3f}"])

    # ------------------------------------------------------------------ what goes to the vehicle

    def _lockstep_hold(self) -> int:
        """No holds: the shadow world steps on the team's records, which may come at any period."""
        return 0

    def _send_setpoint(self) -> None:
        if self.config.dry_run or self.phase == "connect":
            if self.config.lockstep and self._lockstep_step >= 0:
                self.link.lockstep_done(self._lockstep_step)
            return
        self.sent_setpoints += 1
        super()._send_setpoint()

    def _shutdown(self) -> None:
        if self.config.dry_run or self.taken_over:
            if self.link is not None:
                if self.config.lockstep and self.link.vehicle_addr is not None:
                    try:
                        self.link.lockstep_goodbye()
                    except OSError:
                        pass
                self.link.close()
            return
        super()._shutdown()


def shadow_summary(agent: FlyAgent) -> str:
    """One line: the shadow mission's steps, end and metrics, and where the run's files are."""
    out = agent.shadow.outcome()
    values = "  ".join(f"{k} {v:.3f}" for k, v in out.metrics.items() if math.isfinite(v))
    end = out.cause if out.ended else f"stopped at step {out.steps}"
    mode = "dry run, nothing sent" if agent.config.dry_run else f"{agent.sent_setpoints} setpoints sent"
    return (f"shadow mission {out.profile} (episode seed {out.episode_seed}): {out.steps}/{out.max_steps} steps, "
            f"{end} | {values} | {agent.report.decisions} decisions, {mode} | run folder {agent.run_dir}")
