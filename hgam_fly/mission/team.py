"""A team's shadow mission, kept in agreement across the members' companion computers.

Beside external autopilots every member runs the mission world itself (virtual PoIs, energy,
charging). The worlds agree because they step the same rules on the same inputs: each member
records, once per mission step, where it was at the end of the step and how far it flew during it
(an HGAM_TEAM_STEP record), sends the record to every other member over the team link, and steps
its world with every member's record for that step, its own included. Nobody's world uses what
only it knows.

    shadow = TeamShadow(MissionWorld(profile, seed), index=1)
    shadow.take(record)                        # every record that arrives, own ones too
    if shadow.complete(shadow.next_step) or waited_long_enough:
        shadow.apply(shadow.next_step, estimate)    # -> True when the world moved on

The protocol, per step ``k`` (0 is the start):

1. **Start.** The leader (the lowest member index heard on the link) sends step 0 with the START
   flag and the ``members`` that fly the mission, once every member it hears is on its altitude
   layer. A member that receives it records its own step 0 (its position now) and starts its
   step clock: step ``k`` is due ``k * step_s`` after the leader's START time when the members
   share one vehicle clock (our simulator in lockstep), else after its own receipt of START.
2. **Records.** When step ``k`` is due a member sends its record of ``k``. With each record goes
   the CRC-32 digest of its world after the latest step it applied (``digest_step``).
3. **Apply.** A world applies step ``k`` once it holds every member's record of ``k`` (the
   members still in its mission). Waiting too long (the caller's ``wait``), it applies the step
   with an **estimate** for each missing member (its tracked position) and counts it in
   ``estimated``: from then on that world may differ from the others.
4. **Loss.** A member whose records are missing for ``lost_after`` consecutive steps leaves the
   mission in that world (as a lost UAV). One that said GOODBYE (its last record again, flagged)
   leaves in the step after that record, in every world that heard it by then: whether the
   GOODBYE came before or after a mate applied the member's last step changes nothing.
   A member that returns later is tracked again by the others' perception (it is still in the
   air), but stays out of their missions: lost UAVs do not come back.
5. **Checks.** Every digest that comes in is compared with this world's own digest of the same
   step; a difference is counted in ``disagreements`` with the first step it was seen at.

Failure modes, and what they do: a record later than the wait (a slow or lossy link) makes the
worlds step on different inputs, and the digests say so within a step; the metrics of each world
are then its own. A member that falls silent for longer than ``lost_after`` steps is lost in
every world that missed it, at the step each missed it at (the same step when the silence is a
crash, seen by all). A partitioned team (two groups that cannot hear each other) runs two
missions, each losing the other group. The leader's START is the one message every member must
hear: it is repeated until every member's step 0 has been heard.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hgam_fly.mission.world import MissionWorld

START, GOODBYE = 1, 2
NO_DIGEST = 0xFFFFFFFF       # digest_step of a record sent before its world applied a step
DIGESTS_KEPT = 256


@dataclass(frozen=True)
class StepRecord:
    """One member's HGAM_TEAM_STEP: where it was at the end of ``step`` and how far it flew."""

    member: int
    step: int
    time_s: float
    x: float
    y: float
    moved: float
    alive: bool = True
    flags: int = 0
    members: int = 0             # START: bitmask of the members that fly the mission
    digest_step: int = -1
    digest: int = 0

    @classmethod
    def from_message(cls, msg) -> StepRecord:
        return cls(member=int(msg.member), step=int(msg.step), time_s=msg.time_usec / 1e6, x=float(msg.x),
                   y=float(msg.y), moved=float(msg.moved), alive=bool(msg.alive), flags=int(msg.flags),
                   members=int(msg.members), digest=int(msg.digest),
                   digest_step=-1 if int(msg.digest_step) == NO_DIGEST else int(msg.digest_step))

    def fields(self) -> tuple:
        """The HGAM_TEAM_STEP fields, in ``MAVLink.hgam_team_step_encode`` order."""
        return (max(round(self.time_s * 1e6), 0), self.members, self.step,
                NO_DIGEST if self.digest_step < 0 else self.digest_step, self.digest & 0xFFFFFFFF, self.x, self.y,
                self.moved, self.member, int(self.alive), self.flags)


@dataclass
class Disagreement:
    step: int
    member: int
    theirs: int
    ours: int


@dataclass
class TeamShadow:
    """One member's shadow of the team's mission (see the module docstring)."""

    world: MissionWorld
    index: int
    lost_after: int = 4                       # steps of missing records after which a member is lost
    records: dict[int, dict[int, StepRecord]] = field(default_factory=dict)   # step -> member -> record
    members: np.ndarray | None = None         # (U,) bool: who flies the mission (set by START)
    start: StepRecord | None = None           # the leader's START record
    estimated: int = 0                        # member-steps applied from an estimate
    missed: np.ndarray = field(init=False)    # (U,) consecutive steps without a record
    last_xy: np.ndarray = field(init=False)   # (U, 2) each member's position at the last applied step
    digests: dict[int, int] = field(default_factory=dict)   # step -> this world's digest after it
    disagreements: list[Disagreement] = field(default_factory=list)
    goodbye: dict[int, int] = field(default_factory=dict)   # member -> its last step
    checked: int = 0                          # digests compared with this world's

    def __post_init__(self) -> None:
        u = self.world.n_uav
        self.missed = np.zeros(u, np.int64)
        # where a member is taken to be until its first record: its start position in the layout
        self.last_xy = self.world.start_xy.copy()
        self.applied = -1                     # the last step applied (0: begun)
        self._pending_digests: list[tuple[int, int, int]] = []   # (member, step, digest) not yet checkable

    # ------------------------------------------------------------------ records in

    @property
    def started(self) -> bool:
        return self.start is not None

    @property
    def next_step(self) -> int:
        return self.applied + 1

    def take(self, rec: StepRecord) -> None:
        """Keep a record (own or a mate's); a START begins the team's mission."""
        u = self.world.n_uav
        if not 0 <= rec.member < u or rec.step < 0:
            return
        if rec.flags & START and self.start is None and rec.step == 0:
            self.start = rec
            self.members = np.array([(rec.members >> i) & 1 == 1 for i in range(u)])
        if rec.step > self.applied:
            self.records.setdefault(rec.step, {})[rec.member] = rec
        if rec.flags & GOODBYE:
            self.goodbye[rec.member] = min(self.goodbye.get(rec.member, rec.step), rec.step)
        if rec.member != self.index and rec.digest_step >= 0 and rec.step > 0:
            self._pending_digests.append((rec.member, rec.digest_step, rec.digest))
            self._check_digests()

    def in_mission(self, step: int | None = None) -> np.ndarray:
        """(U,) bool: members whose records this world still needs (of ``step``: not those that
        said GOODBYE after an earlier step)."""
        if self.members is None:
            return np.zeros(self.world.n_uav, bool)
        need = self.members.copy() if self.applied < 0 else self.members & self.world.env.state.alive[0]
        if step is not None:
            for j, last in self.goodbye.items():
                if last < step:
                    need[j] = False
        return need

    def missing(self, step: int) -> list[int]:
        have = self.records.get(step, {})
        return [int(j) for j in np.flatnonzero(self.in_mission(step)) if j not in have]

    def complete(self, step: int) -> bool:
        return self.started and not self.missing(step)

    # ------------------------------------------------------------------ stepping

    def apply(self, step: int, estimate: Callable[[int], tuple[float, float]] | None = None) -> bool:
        """Apply ``step`` (it must be :attr:`next_step`) with the records held, and ``estimate(j)``
        (x, y) for each member missing (None: the member's last applied position). False when
        the mission has not started or the step is not the next one."""
        w = self.world
        if not self.started or step != self.next_step or (w.episode_done and step > 0):
            return False
        have = self.records.pop(step, {})
        need = self.in_mission(step)
        xy = self.last_xy.copy()
        moved = np.zeros(w.n_uav)
        for j in range(w.n_uav):
            rec = have.get(j)
            if rec is not None:
                xy[j] = (rec.x, rec.y)
                moved[j] = rec.moved
                self.missed[j] = 0
            elif need[j]:
                est = estimate(j) if estimate is not None else None
                if est is not None and step > 0:
                    xy[j] = est
                    moved[j] = float(np.hypot(*(xy[j] - self.last_xy[j])))
                elif step == 0 and est is not None:
                    xy[j] = est
                self.missed[j] += 1
                self.estimated += 1
        if step == 0:
            w.begin(self.start.time_s, xy, members=self.members)
        else:
            w.advance(xy, moved)
        self.last_xy = xy
        self.applied = step
        for j in range(w.n_uav):
            gone = self.goodbye.get(j)
            if w.env.state.alive[0, j] and ((gone is not None and gone < step) or self.missed[j] >= self.lost_after):
                w.lose(j)
        self.digests[step] = w.digest()
        self.digests.pop(step - DIGESTS_KEPT, None)
        self._check_digests()
        return True

    def _check_digests(self) -> None:
        keep = []
        for member, step, digest in self._pending_digests:
            ours = self.digests.get(step)
            if ours is None:
                if step > self.applied:
                    keep.append((member, step, digest))   # not there yet: check when it is
                continue
            self.checked += 1
            if ours != digest:
                self.disagreements.append(Disagreement(step, member, digest, ours))
        self._pending_digests = keep

    @property
    def digest(self) -> tuple[int, int]:
        """(step, digest) of this world after the last applied step."""
        return self.applied, self.digests.get(self.applied, 0)

    def summary(self) -> dict:
        return {"applied": self.applied, "estimated": self.estimated, "digests_checked": self.checked,
                "disagreements": len(self.disagreements),
                "first_disagreement": (vars(self.disagreements[0]) if self.disagreements else None),
                "digest": self.digest[1],
                "lost": [int(j) for j in np.flatnonzero(~self.world.env.state.alive[0])] if self.applied >= 0 else []}
