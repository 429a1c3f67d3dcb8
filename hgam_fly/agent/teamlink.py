"""``hgam-fly fly --team-link URL``: one member of a team flying external autopilots, its mates
heard over the team link (:mod:`hgam_fly.link.team`), its shadow mission kept in agreement with
theirs (:mod:`hgam_fly.mission.team`).

    agent = TeamFlyAgent(FlyConfig(connect="udpin://0.0.0.0:14541", index=1, team_link="udp://127.0.0.1:15640"))
    agent.run()

What it adds to :class:`~hgam_fly.agent.fly.FlyAgent`, every control period:

- **Hear and tell.** It reads what the team link has delivered: mates' HGAM_TEAM_STATE go to the
  perception (their Kalman filters, as the simulator's relay feeds them), HGAM_TEAM_STEP records
  to the shadow. It sends its own HGAM_TEAM_STATE (position and velocity in the mission frame,
  its mission energy).
- **Start together.** The leader (the lowest index heard) sends START once every mate it hears
  is on its layer (or ``start_deadline_s`` after it reached its own); the others record their
  step 0 when it arrives.
- **Step together.** At each mission step it sends its record (position, distance flown, the
  digest of its world; with the two records before it again, so that one lost record is
  recovered a step later), waits up to ``team_wait_s`` of vehicle time for the mates' records of
  the step (in lockstep also a moment inside the period, when the mates decide the same period),
  then steps its world, estimating any member still missing from its Kalman filter.
- **Leave cleanly.** When it stops it sends GOODBYE, so that the mates take it out of their
  missions at the same step.

The run folder's ``shadow.json`` gains ``team``: the link's counters and the shadow's agreement
(digests compared, disagreements, estimates, who was lost).
"""

from __future__ import annotations

import math
import select
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np

from hgam_fly.agent.fly import FlyAgent, FlyConfig
from hgam_fly.jsonio import write_json
from hgam_fly.link.signing import load_signing_key
from hgam_fly.link.team import TeamLink, pack_members, parse_team_link
from hgam_fly.mission.team import GOODBYE, START, StepRecord, TeamShadow
from hgam_fly.world.geometry import clearance

_TIME_EPS_S = 1e-6
PROGRESS_EVERY_STEPS = 50
RESEND = 2                     # own records sent again with each new one
LOCKSTEP_WAIT_WALL_S = 0.02    # lockstep: wall time to wait inside a period for the mates' records
ESTIMATE_CLEARANCE = 2.0       # UAV radii an estimated position keeps from obstacles and walls


def _f32(value: float) -> float:
    return float(np.float32(value))


class TeamFlyAgent(FlyAgent):
    """A :class:`FlyAgent` in a team of external autopilots (see the module docstring)."""

    def __init__(self, config: FlyConfig):
        super().__init__(config)
        cfg = self.config
        plan = parse_team_link(cfg.team_link, self.profile.team.size)
        key = load_signing_key(cfg.team_key) if cfg.team_key is not None else None
        self.team = TeamLink(plan, cfg.index, signing_key=key, loss=cfg.team_loss, latency_s=cfg.team_latency_s,
                             seed=cfg.seed)
        self.team_shadow = TeamShadow(self.shadow, cfg.index, lost_after=cfg.team_lost_after)
        self.same_clock = cfg.lockstep if cfg.team_same_clock is None else cfg.team_same_clock
        self._t_start = math.nan           # this member's vehicle time of step 0
        self._own_sent = -1                # the last step this member has sent its record of
        self._sent_at: dict[int, float] = {}   # step -> vehicle time this member sent its record of it
        self._sent: list[StepRecord] = []  # own records sent last (resent with the next ones)
        self._blocked_for = -1             # lockstep: the step this member last waited inside a period for
        self._flown = 0.0                  # units flown, as its records say (path at the control rate)
        self._straight = 0.0               # units between its records' positions (straight lines)
        self._last_rec_xy: tuple[float, float] | None = None
        self._path = 0.0                   # own horizontal distance flown since the last record, units
        self._prev_xy: np.ndarray | None = None
        self._mission_since_s = math.nan
        self._last_start_sent = -math.inf

    # ------------------------------------------------------------------ every control period

    def _tick(self, now_s: float) -> None:
        self._hear(now_s)
        if self.perception.has_position and self._prev_xy is not None and self.team_shadow.applied >= 0:
            self._path += float(np.hypot(*(self.perception.pos - self._prev_xy)))
        self._prev_xy = self.perception.pos.copy() if self.perception.has_position else None
        if self.team_shadow.applied >= 0 and self.perception.has_position:
            # the world's latest position of this UAV, where its PoIs in view and lasers are taken (as
            # beside the simulator): now, not at the last step it applied, which a slow link delays
            self.shadow.pos_xy[self.config.index] = self.perception.pos
        super()._tick(now_s)
        self._tell(now_s)

    def _hear(self, now_s: float) -> None:
        for msg in self.team.receive(now_s):
            kind = msg.get_type()
            if kind == "HGAM_TEAM_STATE":
                self.perception.handle(msg)
            elif kind == "HGAM_TEAM_STEP":
                self.team_shadow.take(StepRecord.from_message(msg))

    def _tell(self, now_s: float) -> None:
        per, w, i = self.perception, self.shadow, self.config.index
        if not per.has_position:
            return
        s = w.env.state
        muav = i < self.profile.team.muavs
        alive = bool(s.alive[0, i]) if self.team_shadow.applied >= 0 else True
        e_rem = float(s.e_rem[0, i]) if muav else math.nan
        e_chg = float(s.e_chg[0, i]) if muav else math.nan
        battery = e_rem / self.profile.energy.battery_max if muav else 1.0
        vx, vy = per.vel / self.step_s
        self.team.send("HGAM_TEAM_STATE", max(round(now_s * 1e6), 0), float(per.pos[0]), float(per.pos[1]),
                       float(per.alt), float(vx), float(vy), battery, e_rem, e_chg, self.sysid,
                       0 if muav else 1, int(alive))

    # ------------------------------------------------------------------ the shared mission

    def _start_shadow(self, now_s: float) -> None:
        """(The team's mission starts in :meth:`_poll_mission`, together.)"""

    def _leader(self) -> int:
        heard = [j for j in range(self.profile.team.size)
                 if j == self.config.index or (self.perception.tracker.known[j] and self.perception.mates_ok[j])]
        return min(heard)

    def _mates_on_station(self) -> bool:
        per = self.perception
        alts = self.shadow.altitudes
        tol = self.alt_radius_m / self.unit_m
        for j in range(self.profile.team.size):
            if j == self.config.index or not (per.tracker.known[j] and per.mates_ok[j]):
                continue
            if not abs(per.mates_alt[j] - alts[j]) <= tol:
                return False
        return True

    def _record(self, step: int, now_s: float, flags: int = 0, members: int = 0) -> StepRecord:
        per, ts = self.perception, self.team_shadow
        d_step, d = ts.digest
        alive = bool(self.shadow.env.state.alive[0, self.config.index]) if ts.applied >= 0 else True
        # as the mates receive it: MAVLink carries float32, and every world must step on the same numbers
        rec = StepRecord(member=self.config.index, step=step, time_s=now_s, x=_f32(per.pos[0]), y=_f32(per.pos[1]),
                         moved=_f32(self._path) if step > 0 else 0.0, alive=alive, flags=flags, members=members,
                         digest_step=d_step, digest=d)
        self.team.send("HGAM_TEAM_STEP", *rec.fields())
        return rec

    def _start_team(self, now_s: float) -> bool:
        """Start the shared mission (leader) or join it (START heard); True once this member has
        recorded its step 0."""
        ts, cfg = self.team_shadow, self.config
        if self._own_sent >= 0:
            if ts.start is not None and ts.start.member == cfg.index and ts.missing(0) \
                    and now_s - self._last_start_sent >= self.step_s:
                self.team.send("HGAM_TEAM_STEP", *ts.start.fields())     # repeat START until all joined
                self._last_start_sent = now_s
            return True
        if math.isnan(self._mission_since_s):
            self._mission_since_s = now_s
        if ts.start is None:
            waited = now_s - self._mission_since_s
            if self._leader() != cfg.index or not (self._mates_on_station() or waited >= self.shadow.start_deadline_s):
                return False
            members = [cfg.index] + [j for j in range(self.profile.team.size) if j != cfg.index
                                     and self.perception.tracker.known[j] and self.perception.mates_ok[j]]
            self._anchor()
            rec = self._record(0, now_s, flags=START, members=pack_members(members))
            self._last_start_sent = now_s
        else:
            self._anchor()
            rec = self._record(0, now_s)
        ts.take(rec)
        self._t_start = ts.start.time_s if self.same_clock else now_s
        self._own_sent, self._path = 0, 0.0
        self._sent_at = {0: now_s}
        self._sent = [rec]
        return True

    def _anchor(self) -> None:
        per, w = self.perception, self.shadow
        if self.config.anchor == "start":
            start = w.start_ned_m()[self.config.index]
            per.ned_offset_m[:2] = start[:2] - per.pos_ned_m[:2]
        per.pos[:], per.alt = w.scale.from_ned_m(per.pos_ned_m + per.ned_offset_m)
        self._prev_xy = per.pos.copy()

    def _estimate(self, now_s: float):
        """Where a member whose record is missing is taken to be: its Kalman prediction to now, unless
        that comes within ``ESTIMATE_CLEARANCE`` UAV radii of an obstacle or wall (a prediction from a
        late report can run through one, and a collision in the shadow world ends the mission for
        everyone): then where its last record put it, a position it really flew."""
        pos, _vel = self.perception.tracker.predict(now_s)
        known = self.perception.tracker.known
        s, rules = self.shadow.env.state, self.shadow.env.world.rules
        last = self.team_shadow.last_xy

        def estimate(j: int):
            if not known[j]:
                return None
            x, y = float(pos[j, 0]), float(pos[j, 1])
            gap = clearance(x, y, s.cyl[0], s.cyl_on[0], s.box[0], s.box_on[0], rules.width, rules.height)
            if not gap > ESTIMATE_CLEARANCE * rules.uav_radius:
                return float(last[j, 0]), float(last[j, 1])
            return x, y
        return estimate

    def _wait_for(self, step: int, now_s: float) -> None:
        """Lockstep: the mates decide this same period; wait a moment (wall) for their records of
        ``step``, unless what is missing is known to come later (the emulated latency)."""
        deadline = time.monotonic() + LOCKSTEP_WAIT_WALL_S
        ts = self.team_shadow
        while not ts.complete(step) and not self.team.held_until_later(now_s):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            select.select([self.team.sock], [], [], min(remaining, 0.005))
            self._hear(now_s)

    def _send_own_records(self, now_s: float) -> None:
        """This member's records of every step now due, each with the two before it again (a lost
        record is then recovered a step later instead of estimated)."""
        ts = self.team_shadow
        due = math.floor((now_s - self._t_start) / self.step_s + _TIME_EPS_S)
        while self._own_sent < min(due, self.profile.world.max_steps):
            rec = self._record(self._own_sent + 1, now_s)
            ts.take(rec)
            self._own_sent += 1
            self._sent_at[self._own_sent], self._path = now_s, 0.0
            self._sent_at.pop(self._own_sent - 64, None)
            self._sent.append(rec)
            self._flown += rec.moved
            if self._last_rec_xy is not None:
                self._straight += math.hypot(rec.x - self._last_rec_xy[0], rec.y - self._last_rec_xy[1])
            self._last_rec_xy = (rec.x, rec.y)
            for old in self._sent[-1 - RESEND:-1]:
                self.team.send("HGAM_TEAM_STEP", *old.fields())
            del self._sent[:-RESEND - 1]

    def _poll_mission(self, now_s: float) -> int | None:
        ts, w = self.team_shadow, self.shadow
        if not self._start_team(now_s):
            return None
        self._send_own_records(now_s)
        k = ts.next_step
        if k > self._own_sent:
            return None
        if not ts.complete(k):
            if self.config.lockstep and self._blocked_for != k:
                self._blocked_for = k
                self._wait_for(k, now_s)
            # (waited for since this member recorded step k: the steps after it do not restart the wait)
            if not ts.complete(k) and now_s - self._sent_at.get(k, -math.inf) < self.config.team_wait_s:
                return None
        if not ts.apply(k, self._estimate(now_s)) or self._shadow_step(now_s, k) is None:
            return None
        if k % PROGRESS_EVERY_STEPS == 0:
            print(f"team step {k}/{self.profile.world.max_steps} | {w.status()} | digests: {ts.checked} compared, "
                  f"{len(ts.disagreements)} differ, {ts.estimated} estimates", file=sys.stderr, flush=True)
        return k

    # ------------------------------------------------------------------ the end

    def run(self):
        try:
            return super().run()
        finally:
            self._goodbye()
            write_json(self.run_dir / "team.json", self.team_summary())
            self.team.close()

    def _goodbye(self) -> None:
        """The last record again, flagged GOODBYE: a mate that takes it for that step's record
        (the original lost, or not yet applied) steps the same world as with the original."""
        if self._own_sent < 0 or not self._sent:
            return
        step, digest = self.team_shadow.digest
        rec = replace(self._sent[-1], flags=self._sent[-1].flags | GOODBYE, digest_step=step, digest=digest)
        for _ in range(3):      # a lossy link: say it more than once
            self.team.send("HGAM_TEAM_STEP", *rec.fields())

    def team_summary(self) -> dict[str, Any]:
        out = self.shadow.outcome()
        return {"member": self.config.index, "link": vars(self.team.counters), **self.team_shadow.summary(),
                "flown": self._flown, "flown_straight": self._straight,
                "steps": out.steps, "ended": out.ended, "cause": out.cause, "metrics": out.metrics}
