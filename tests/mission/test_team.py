"""A team's shadow missions: worlds stepped on the same records agree, and say so when they do not."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.mission.team import GOODBYE, START, StepRecord, TeamShadow
from hgam_fly.mission.world import MissionWorld


def _team(profile, n=3):
    return [TeamShadow(MissionWorld(profile, 0), i) for i in range(n)]


def _records(world: MissionWorld, step: int, rng) -> list[StepRecord]:
    """Every member's record of ``step``: the UAVs wander from the layout's start positions."""
    u = world.n_uav
    xy = world.start_xy + 0.1 * step * np.array([[1.0, 0.5]] * u) + rng.normal(0, 0.02, (u, 2))
    return [StepRecord(member=j, step=step, time_s=step * 0.5, x=float(xy[j, 0]), y=float(xy[j, 1]),
                       moved=0.0 if step == 0 else 0.12, flags=START if (step == 0 and j == 0) else 0,
                       members=0b111 if (step == 0 and j == 0) else 0) for j in range(u)]


def test_worlds_stepped_on_the_same_records_agree_step_for_step(profile):
    team = _team(profile)
    rng = np.random.default_rng(0)
    for step in range(40):
        recs = _records(team[0].world, step, rng)
        for shadow in team:
            for rec in reversed(recs):              # arrival order does not matter
                shadow.take(rec)
            assert shadow.complete(step)
            assert shadow.apply(step)
    digests = {s.digest for s in team}
    assert len(digests) == 1 and team[0].applied == 39
    assert team[0].world.step == 39 and team[0].world.metrics["C"] > 0
    np.testing.assert_array_equal(team[0].world.env.state.poi_data, team[2].world.env.state.poi_data)


def test_a_world_that_estimates_a_missing_record_is_told_by_the_digests(profile):
    a, b = _team(profile, 2)
    rng = np.random.default_rng(1)
    for step in range(6):
        recs = _records(a.world, step, rng)
        for r in recs:
            a.take(r)
        for r in recs:
            if not (step == 3 and r.member == 2):   # b never gets member 2's record of step 3
                b.take(r)
        a.apply(step)
        b.apply(step, estimate=lambda j: (1.0, 1.0))
    assert b.estimated == 1 and a.estimated == 0
    assert a.digest[0] == b.digest[0] and a.digest[1] != b.digest[1]
    # a's next record carries its digest of step 5: b sees the difference
    b.take(StepRecord(member=0, step=6, time_s=3.0, x=1.0, y=1.0, moved=0.1, digest_step=5, digest=a.digest[1]))
    assert b.checked == 1 and len(b.disagreements) == 1 and b.disagreements[0].step == 5


def test_a_silent_member_is_lost_after_lost_after_steps_and_a_goodbye_after_its_step(profile):
    (a,) = _team(profile, 1)
    a.lost_after = 3
    rng = np.random.default_rng(2)
    for step in range(8):
        for r in _records(a.world, step, rng):
            if r.member == 2 and step >= 2:          # the CUAV falls silent from step 2
                continue
            if r.member == 1 and step == 4:
                r = StepRecord(**{**vars(r), "flags": GOODBYE})
            a.take(r)
        a.apply(step)
    alive = a.world.env.state.alive[0]
    assert not alive[2] and a.missed[2] == 3          # lost once its third record was missing (step 4)
    assert not alive[1] and alive[0]                  # left after its GOODBYE at step 4
    assert a.summary()["lost"] == [1, 2]


def test_nothing_applies_before_start_or_out_of_order(profile):
    (a,) = _team(profile, 1)
    assert not a.apply(0) and not a.started
    recs = _records(a.world, 0, np.random.default_rng(3))
    for r in recs:
        a.take(r)
    assert not a.apply(1) and a.apply(0) and not a.apply(0)
    assert a.world.started_s == 0.0
    np.testing.assert_allclose(a.world.env.state.pos[0], [[r.x, r.y] for r in recs])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_advance_refuses_non_finite_positions(profile, bad):
    w = MissionWorld(profile, 0)
    w.begin(0.0, w.start_xy)
    xy = w.start_xy.copy()
    xy[1, 0] = bad
    with pytest.raises(ValueError, match="finite"):
        w.advance(xy, np.zeros(w.n_uav))


def test_a_mate_lost_to_silence_stays_out_of_the_mission_when_it_returns(profile):
    """Lost UAVs do not come back: its later records neither revive it nor hold the others up."""
    a, b = _team(profile, 2)
    for shadow in (a, b):
        shadow.lost_after = 2
    rng = np.random.default_rng(4)
    for step in range(12):
        recs = _records(a.world, step, rng)
        for shadow in (a, b):
            for r in recs:
                if r.member == 2 and 3 <= step < 6:      # silent for three steps, then back
                    continue
                shadow.take(r)
            assert shadow.apply(step, estimate=lambda j: (2.0, 2.0))
            if step >= 6:
                assert 2 not in shadow.missing(step + 1)        # nobody waits for a lost mate
    for shadow in (a, b):
        assert not shadow.world.env.state.alive[0, 2] and shadow.in_mission()[2] == np.False_
        assert shadow.missed[2] == 0                     # its records came again ...
    assert a.digest == b.digest                          # ... and both worlds agree it stays lost


def test_a_goodbye_before_or_after_a_mate_applied_the_last_step_gives_the_same_world(profile):
    """The member's GOODBYE is its last record again: a mate that hears it before it applies that
    step and one that hears it after step the same world, and both lose the member in the step after."""
    early, late = _team(profile, 2)
    rng = np.random.default_rng(4)
    last = 5
    for step in range(last + 3):
        records = list(_records(early.world, step, rng))
        for shadow in (early, late):
            for r in records:
                if r.member == 1 and step > last:      # member 1 has left after its record of `last`
                    continue
                shadow.take(r)
        goodbye = next(StepRecord(**{**vars(r), "flags": GOODBYE}) for r in records if r.member == 1) \
            if step == last else None
        if goodbye is not None:
            early.take(goodbye)                        # heard before applying step `last`
        for shadow in (early, late):
            assert shadow.complete(step)               # nobody waits for the member that left
            assert shadow.apply(step)
        if goodbye is not None:
            late.take(goodbye)                         # heard after it
        assert early.digest == late.digest
        assert early.world.env.state.alive[0, 1] == (step <= last)
    assert early.estimated == late.estimated == 0
