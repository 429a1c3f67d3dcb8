"""run_sim / hgam-fly sim, the clocks' bookkeeping and the team relay."""

from __future__ import annotations

import argparse
import re
import time

import pytest

from hgam_fly.cli.sim import add_sim_arguments
from hgam_fly.cli.sim import cmd_vehicles_alone as cmd_sim
from hgam_fly.errors import MissionError, SimConfigError
from hgam_fly.link.px4 import mode_name
from hgam_fly.link.tlog import read_tlog
from hgam_fly.mission.payload import SharedState
from hgam_fly.mission.relay import TeamRelay
from hgam_fly.sim.clock import LockstepClock, RealTimeClock
from hgam_fly.sim.runner import SimConfig, Simulator, run_sim
from tests.sim.fakes import FakeFleet, free_base_port


def test_run_sim_runs_the_real_fleet_and_logs_every_vehicle(tmp_path):
    from hgam_fly.resources import resource_dir

    world = tmp_path / "elsewhere.yaml"     # the paper's world file, moved to another place on Earth
    text = (resource_dir("sim") / "worlds" / "paper.yaml").read_text()
    text = re.sub(r"lat_deg: [-0-9.]+", "lat_deg: 10.0", text)
    text = re.sub(r"lon_deg: [-0-9.]+", "lon_deg: 20.0", text)
    world.write_text(re.sub(r"alt_amsl_m: [-0-9.]+", "alt_amsl_m: 100.0", text))
    base = free_base_port(3)
    report = run_sim(team="2m1c", base_port=base, bind_base_port=base + 2000, duration_s=0.3,
                     tlog_dir=tmp_path / "logs", world=world)
    assert report.steps == 30 and report.sim_time_s == pytest.approx(0.3)
    assert [p.name for p in report.tlogs] == ["vehicle-1.tlog", "vehicle-2.tlog", "vehicle-3.tlog"]
    assert report.tlogs[0].parent.parent == tmp_path / "logs"   # tlog_dir/<run stamp>/
    assert report.ports == [(base + 2000 + i, base + i) for i in range(3)]
    heartbeats = [m for _, m in read_tlog(report.tlogs[2]) if m.get_type() == "HEARTBEAT"]
    assert heartbeats and heartbeats[0].get_srcSystem() == 3
    gp = next(m for _, m in read_tlog(report.tlogs[0]) if m.get_type() == "GLOBAL_POSITION_INT")
    assert abs(gp.lat - 10.0e7) < 10 and abs(gp.lon - 20.0e7) < 10      # vehicle 0 starts at the origin
    assert abs(gp.alt - 100_000) < 100                                  # mm AMSL, on the ground
    assert "30 steps" in report.summary()


def test_cmd_sim_runs_the_vehicles_alone(tmp_path, capsys):
    base = free_base_port(2)
    parser = argparse.ArgumentParser()
    add_sim_arguments(parser)
    args = parser.parse_args(["--no-agents", "--uavs", "1m1c", "--duration", "0.2", "--tlog-dir", str(tmp_path),
                              "--base-port", str(base), "--bind-base-port", str(base + 2000),
                              "--stream-rate", "LOCAL_POSITION_NED=50"])
    assert cmd_sim(args) == 0
    err = capsys.readouterr().err
    assert f"udpin://0.0.0.0:{base}" in err and "vehicle 1 (system 2)" in err
    assert len(list(tmp_path.glob("*/vehicle-*.tlog"))) == 2
    with pytest.raises(SystemExit):
        parser.parse_args(["--stream-rate", "NOPE=3"])


def test_run_sim_with_a_signing_key_file(tmp_path):
    key = tmp_path / "key"
    key.write_text("a passphrase\n")
    base = free_base_port(1)
    report = run_sim(team="1m0c", base_port=base, bind_base_port=base + 2000, duration_s=0.05,
                     tlog_dir=tmp_path, signing_key=key, fleet=FakeFleet(1))
    frames = [m for _, m in read_tlog(report.tlogs[0])]
    assert frames and all(m._header.incompat_flags & 1 for m in frames)   # the vehicle signs what it sends


def test_mode_names():
    assert mode_name(4, 3) == "AUTO.LOITER" and mode_name(6, 0) == "OFFBOARD" and mode_name(9, 0) == "MODE9"


def test_clock_settings_are_checked():
    with pytest.raises(SimConfigError, match="control period"):
        RealTimeClock(0.0)
    with pytest.raises(SimConfigError, match="lockstep timeout"):
        LockstepClock(0.02, timeout_s=0.0)
    clock = LockstepClock(0.02)
    clock.start()
    for _ in range(3):
        clock.advance()
    assert clock.now_s() == pytest.approx(0.06)


class _Host:
    """A clock host whose client answers ``answer_s`` wall seconds after the wait starts; it
    records the timeout of every service call."""

    def __init__(self, answer_s: float) -> None:
        self.answer_s, self.timeouts, self._ready_at = answer_s, [], 0.0

    def begin(self) -> None:
        self._ready_at = time.perf_counter() + self.answer_s

    def service(self, timeout_s: float) -> None:
        self.timeouts.append(timeout_s)
        time.sleep(min(timeout_s, max(self._ready_at - time.perf_counter(), 0.0)))

    def all_ready(self) -> bool:
        return time.perf_counter() >= self._ready_at

    def beacon(self) -> None:
        pass

    def timed_out(self) -> None:
        pass

    def stop_requested(self) -> bool:
        return False


def test_the_lockstep_clock_polls_for_fast_clients_and_sleeps_for_slow_ones():
    with pytest.raises(SimConfigError, match="lockstep spin"):
        LockstepClock(0.02, spin_s=-1e-6)
    clock = LockstepClock(0.02, spin_s=0.02)
    fast = _Host(answer_s=0.0005)
    for _ in range(5):
        fast.begin()
        clock.wait(fast)
    assert fast.timeouts and all(t == 0.0 for t in fast.timeouts)       # polled, never slept
    assert 0.0 < clock.typical_wait_s < 0.02
    slow = _Host(answer_s=0.08)                                          # an agent deciding
    for _ in range(5):
        slow.begin()
        clock.wait(slow)
    assert clock.typical_wait_s > 0.02
    slow.timeouts.clear()
    slow.begin()
    clock.wait(slow)
    assert slow.timeouts[0] > 0.0                                        # asleep at once
    never = LockstepClock(0.02, spin_s=0.0)
    fast.timeouts.clear()
    fast.begin()
    never.wait(fast)
    assert fast.timeouts[0] > 0.0


def _state(i: int, t: float) -> SharedState:
    return SharedState(vehicle=i, time_s=t, pos=(float(i), 0.0, 1.0), vel_xy=(0.0, 0.0), battery=1.0)


def _deliveries(relay: TeamRelay, steps: int = 200, dt: float = 0.02) -> list:
    out = []
    for k in range(steps):
        t = k * dt
        for i in range(relay.n_vehicles):
            relay.publish(_state(i, t), t)
        out += [(k, j, s.vehicle, s.time_s) for j, s in relay.deliver(t)]
    return out


def test_relay_is_deterministic_for_a_seed_and_respects_latency_jitter_and_loss():
    a = _deliveries(TeamRelay(3, latency_s=0.05, jitter_s=0.03, loss=0.2, seed=7))
    b = _deliveries(TeamRelay(3, latency_s=0.05, jitter_s=0.03, loss=0.2, seed=7))
    c = _deliveries(TeamRelay(3, latency_s=0.05, jitter_s=0.03, loss=0.2, seed=8))
    assert a == b and a != c
    assert all(j != sender for _, j, sender, _ in a)                      # nobody hears itself
    ages = [k * 0.02 - t for k, _, _, t in a]
    assert min(ages) >= 0.05 - 1e-9 and max(ages) <= 0.08 + 0.02 + 1e-9   # latency + jitter, rounded up to a step
    relay = TeamRelay(3, loss=0.25, seed=1)
    _deliveries(relay, steps=1000)
    copies = relay.counters.published * 2
    assert relay.counters.lost / copies == pytest.approx(0.25, abs=0.02)
    assert relay.counters.delivered + relay.counters.lost == copies


def test_relay_settings_are_checked():
    with pytest.raises(MissionError, match="probability"):
        TeamRelay(2, loss=1.5)
    with pytest.raises(MissionError, match="latency_s"):
        TeamRelay(2, latency_s=-1.0)


def test_a_fleet_past_mavlinks_system_ids_is_refused_with_the_reason():
    with pytest.raises(SimConfigError, match="at most 254 vehicles"):
        Simulator(FakeFleet(255), SimConfig(realtime=False))
