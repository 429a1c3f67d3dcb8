"""The lockstep clock: time moves only when every vehicle's client is done, and runs reproduce."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hgam_fly.link.client import VehicleLink
from hgam_fly.link.tlog import read_tlog
from hgam_fly.sim.runner import SimConfig, Simulator
from hgam_fly.sim.scripted import ScriptedLockstepClient, ScriptedPlan
from tests.sim.fakes import FakeFleet, free_base_port


def _wait_step(link: VehicleLink, step: int, timeout_s: float = 2.0):
    return link.wait_message("HGAM_LOCKSTEP", timeout_s, lambda m: m.step == step, include_pending=True)


def test_time_advances_only_when_every_client_is_done():
    base = free_base_port(2)
    cfg = SimConfig(realtime=False, base_port=base, bind_base_port=base + 2000, lockstep_beacon_s=0.1)
    with Simulator(FakeFleet(2), cfg) as sim, VehicleLink(base) as a, VehicleLink(base + 1) as b:
        thread = sim.start_background(max_wall_s=20.0)
        try:
            assert _wait_step(a, 0).period_us == 20_000
            _wait_step(b, 0)
            time.sleep(0.3)
            assert sim.clock.step == 0                       # nobody answered: time stands still
            assert len([m for m in a.pump(0.05) if m.get_type() == "HGAM_LOCKSTEP"]) >= 1   # beacons repeat
            a.lockstep_done(0)
            time.sleep(0.2)
            assert sim.clock.step == 0                       # one client of two is not enough
            b.lockstep_done(0)
            _wait_step(a, 1)
            assert sim.clock.step == 1
            a.set_velocity_ned(0.0, 0.0, 0.0)                # a setpoint counts as done, too
            b.set_velocity_ned(0.0, 0.0, 0.0)
            assert _wait_step(b, 2).time_usec == 40_000
        finally:
            sim.stop()
            thread.join(5.0)
    assert sim.result.steps == 2 and sim.result.lockstep_timeouts == 0


def test_a_client_that_never_answered_is_waited_for_at_every_step_and_counted():
    base = free_base_port(1)
    cfg = SimConfig(realtime=False, base_port=base, bind_base_port=base + 2000, lockstep_timeout_s=0.2)
    with Simulator(FakeFleet(1), cfg) as sim:
        report = sim.run(duration_s=0.06, max_wall_s=5.0)      # 3 steps, nobody answers
    # nobody has answered yet: the client may be starting up, so every step waits its timeout
    assert report.steps == 3 and report.lockstep_timeouts == 3
    assert 0.55 < report.wall_s < 2.0


def test_the_clock_keeps_its_pace_when_a_client_leaves_or_falls_silent():
    """The crawl: one client says goodbye, another stops answering; the clock keeps the remaining
    client's pace (steps per second before and after), and a client that answers again is waited for."""
    base = free_base_port(3)
    cfg = SimConfig(realtime=False, base_port=base, bind_base_port=base + 2000, lockstep_timeout_s=0.5,
                    lockstep_beacon_s=0.1)
    with Simulator(FakeFleet(3), cfg) as sim, VehicleLink(base) as a, VehicleLink(base + 1) as b, \
            VehicleLink(base + 2) as c:
        thread = sim.start_background(max_wall_s=30.0)
        links = [a, b, c]

        def steps(active, n, start):
            t0 = time.perf_counter()
            for k in range(start, start + n):
                for link in active:
                    _wait_step(link, k)
                    link.lockstep_done(k)
            return n / (time.perf_counter() - t0)

        try:
            before = steps(links, 100, 0)
            b.lockstep_goodbye()                               # b leaves, saying so
            after_goodbye = steps([a, c], 100, 100)
            after_silence = steps([a], 100, 200)                # c stops answering: one timeout, then a's pace
            rejoined = steps([a, c], 20, 300)                   # c answers again: waited for again
        finally:
            sim.stop()
            thread.join(5.0)
    assert sim.result.lockstep_timeouts == 1
    assert sim.endpoints[1].counters.lockstep_goodbyes == 1
    assert after_goodbye > 0.5 * before and after_silence > 100 / (0.5 + 100 / before) * 0.5
    assert rejoined > 0 and not sim.endpoints[2].client_gone


def _scripted_run(tmp_path, fleet_factory, steps: int = 400) -> tuple[dict, list]:
    base = free_base_port(3)
    cfg = SimConfig(realtime=False, base_port=base, bind_base_port=base + 2000, tlog_dir=tmp_path)
    plan = ScriptedPlan(steps=steps, offboard_step=150, turn_period_steps=2000)
    with Simulator(fleet_factory(3), cfg) as sim, \
            ScriptedLockstepClient([base, base + 1, base + 2], plan=plan) as client:
        thread = sim.start_background(duration_s=steps * cfg.period(), max_wall_s=60.0)
        stats = client.run(max_wall_s=60.0)
        thread.join(30.0)
    tracks = {}
    for path in sorted(tmp_path.glob("vehicle-*.tlog")):
        tracks[path.name] = [(msg.time_boot_ms, msg.x, msg.y, msg.z, msg.vx, msg.vy)
                             for _, msg in read_tlog(path) if msg.get_type() == "LOCAL_POSITION_NED"]
    return tracks, [sim.result, stats]


@pytest.mark.slow
def test_lockstep_runs_with_the_same_seed_give_the_same_tlog_positions(tmp_path):
    from hgam_fly.sim.fleet import Fleet

    first, (rep1, stats1) = _scripted_run(tmp_path / "a", Fleet)
    second, (rep2, _) = _scripted_run(tmp_path / "b", Fleet)
    assert rep1.lockstep_timeouts == 0 and rep2.lockstep_timeouts == 0
    assert stats1.answered == [400, 400, 400]
    assert first.keys() == second.keys() and len(first) == 3
    for name in first:
        assert len(first[name]) >= 200
        assert first[name] == second[name]
    # and the vehicles really flew: offboard at step 150 (3 s), then 3 m/s along a slow circle for 5 s
    track = np.array(first["vehicle-1.tlog"])
    assert track[:, 3].min() < -1.0                                   # took off
    assert np.hypot(track[-1, 4], track[-1, 5]) == pytest.approx(3.0, rel=0.15)


def _serve_until(sim: Simulator, ready: bool = True, timeout_s: float = 2.0) -> None:
    deadline = time.perf_counter() + timeout_s
    while sim.all_ready() != ready and time.perf_counter() < deadline:
        sim.service(0.02)


def test_a_hold_answers_the_steps_it_covers_until_the_vehicle_status_changes():
    from hgam_fly.link.px4 import ARM_DISARM_FORCE, MAV_CMD_COMPONENT_ARM_DISARM
    from hgam_fly.sim.fleet import Fleet

    base = free_base_port(1)
    cfg = SimConfig(realtime=False, base_port=base, bind_base_port=base + 2000)   # 20 ms steps
    with Simulator(Fleet(1), cfg) as sim, VehicleLink(base) as a:
        ep = sim.endpoints[0]
        sim.start()                                      # step 0 announced
        _wait_step(a, 0)
        a.lockstep_done(0, hold_until_step=3)
        _serve_until(sim)
        for _ in range(3):                               # steps 1..3: held, nobody answers
            sim.tick()
            assert sim.all_ready()
        sim.tick()                                       # step 4: waited for again
        assert not sim.all_ready()
        # a hold longer than half of COM_OF_LOSS_T (1 s: 25 steps) is cut there
        a.lockstep_done(4, hold_until_step=1000)
        _serve_until(sim)
        assert ep.lockstep_hold_until == 4 + 25
        sim.tick()
        assert sim.all_ready()
        # the vehicle's status changes (armed): the hold ends at the next step
        assert sim.fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM,
                                      (1.0, float(ARM_DISARM_FORCE), 0.0, 0.0, 0.0, 0.0, 0.0)) == 0
        sim.tick()
        assert not sim.all_ready() and ep.lockstep_hold_until == -1
        # a setpoint answers step 6 and the clock goes on; the hold sent after it covers step 7
        a.set_velocity_ned(0.0, 0.0, 0.0)
        _serve_until(sim)
        sim.tick()
        assert not sim.all_ready()
        a.lockstep_done(6, hold_until_step=9)
        _serve_until(sim)
        assert sim.all_ready() and ep.lockstep_hold_until == 9
        assert ep.counters.lockstep_holds == 3
