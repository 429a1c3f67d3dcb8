"""The simulator's MAVLink benchmarks: the median of repeated runs, and a short lockstep run."""

from __future__ import annotations

import pytest

from hgam_fly.bench.link_bench import CLIENT_SPIN_S, format_link_bench, median_run, run_lockstep_bench
from hgam_fly.errors import SimConfigError
from hgam_fly.sim.scripted import ScriptedLockstepClient


def test_the_median_run_is_kept_with_every_run_s_factor():
    factors = iter([80.0, 40.0, 95.0, 60.0, 70.0])
    hosts = iter([130.0, 250.0, 120.0, 200.0, 140.0])
    got = median_run(lambda: {"realtime_factor": next(factors), "team": "2m1c"}, 5, host_ms=lambda: next(hosts))
    assert got["realtime_factor"] == 70.0 and got["team"] == "2m1c"
    assert got["runs"] == [40.0, 60.0, 70.0, 80.0, 95.0]
    # each run's host speed stays beside its factor through the sort
    assert got["runs_host_ms"] == [250.0, 200.0, 140.0, 130.0, 120.0] and got["host_ms"] == 140.0
    assert median_run(lambda: {"realtime_factor": 3.0}, 1, host_ms=lambda: 1.0)["runs"] == [3.0]
    with pytest.raises(ValueError, match="repeats"):
        median_run(lambda: {"realtime_factor": 1.0}, 0)


def test_a_short_lockstep_run_answers_every_step_and_prints_its_runs():
    r = median_run(lambda: run_lockstep_bench(steps=200), 2)
    assert r["steps"] == 200 and r["lockstep_timeouts"] == 0 and r["dropped"] == 0
    assert r["client"]["answered"] == [200, 200, 200]
    assert r["sim_time_s"] == pytest.approx(200 * 0.02)
    assert r["realtime_factor"] == pytest.approx(r["sim_time_s"] / r["wall_s"])
    assert len(r["runs"]) == 2 and r["realtime_factor"] in r["runs"]
    assert r["client_spin_s"] == CLIENT_SPIN_S and r["lockstep_spin_s"] > 0.0
    line = format_link_bench({"lockstep": r})
    assert "200 steps (4 s)" in line and "median of 2 runs" in line and "the host loop" in line
    assert len(r["runs_host_ms"]) == 2 and all(ms > 0 for ms in r["runs_host_ms"])
    with pytest.raises(SimConfigError, match="spin_s"):
        ScriptedLockstepClient([], spin_s=0.5)
