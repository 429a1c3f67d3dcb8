"""Agent processes forked from the fork server behave as spawned ones: exit status, log, signals."""

from __future__ import annotations

import os
import signal
import time

import pytest

from hgam_fly.agent.cli import READY
from hgam_fly.agent.launcher import AgentLauncher
from tests.sim.fakes import free_base_port


@pytest.mark.parametrize("mode", ["fork", "spawn"])
def test_an_agent_refused_at_start_exits_2_with_the_reason_in_its_log(tmp_path, mode):
    log = tmp_path / "agent.log"
    proc = AgentLauncher(mode).start(["--profile", str(tmp_path / "missing.yaml")], log)
    assert proc.wait(120.0) == 2 and proc.poll() == 2 and proc.returncode == 2
    assert "error:" in log.read_text() and "missing.yaml" in log.read_text()


def _wait_ready(log, proc, timeout_s=120.0):
    deadline = time.monotonic() + timeout_s
    while READY not in (log.read_text() if log.exists() else ""):
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() < deadline
        time.sleep(0.05)


@pytest.mark.parametrize("signum, code", [(signal.SIGKILL, -9), (signal.SIGTERM, 1)])
def test_a_forked_agent_can_be_killed_or_stopped_and_is_reaped(tmp_path, signum, code):
    """SIGKILL reads as -9 (as subprocess.Popen has it); SIGTERM stops the agent through its
    shutdown (exit 1: interrupted, not a finished mission). Nothing is left of it after."""
    launcher = AgentLauncher("fork")
    log = tmp_path / "agent.log"
    port = free_base_port(1)
    proc = launcher.start(["--connect", f"udpin://127.0.0.1:{port}", "--link-timeout", "60"], log)
    _wait_ready(log, proc)
    with pytest.raises(Exception, match="agent process"):      # subprocess.TimeoutExpired
        proc.wait(0.2)
    proc.send_signal(signum)
    assert proc.wait(30.0) == code
    with pytest.raises(ProcessLookupError):
        os.kill(proc.pid, 0)
    assert AgentLauncher.server_pid() is not None              # the server stays for the next agents


def test_the_launch_mode_follows_the_interpreter():
    assert AgentLauncher().mode == "fork"
    assert AgentLauncher(python="/some/other/python").mode == "spawn"
    with pytest.raises(ValueError, match="fork' or 'spawn"):
        AgentLauncher("thread")


@pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="SCHED_BATCH is Linux's")
@pytest.mark.parametrize("lockstep", [True, False])
def test_a_lockstep_agent_runs_as_a_batch_job_and_a_real_time_one_does_not(tmp_path, lockstep):
    launcher = AgentLauncher("fork")
    log = tmp_path / "agent.log"
    port = free_base_port(1)
    proc = launcher.start(["--connect", f"udpin://127.0.0.1:{port}", "--link-timeout", "60",
                           *(["--lockstep"] if lockstep else [])], log)
    try:
        _wait_ready(log, proc)
        assert (os.sched_getscheduler(proc.pid) == os.SCHED_BATCH) == lockstep
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(30.0)
