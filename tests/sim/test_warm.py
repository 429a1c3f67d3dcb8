"""What a first mission run prepares beside the runner (hgam_fly.sim.warm): nothing on a warm
cache, and only what the run needs on a cold one."""

from __future__ import annotations

import pytest

from hgam_fly.sim import autopilot, warm


@pytest.fixture
def cache(monkeypatch):
    """The kernels and the dialect the test says are prepared; everything else is not."""
    ready: set[str] = set()
    monkeypatch.setattr(warm, "cached", lambda module, kernel: f"{module}.{kernel}" in ready)
    monkeypatch.setattr(warm, "generated", lambda: "dialect" in ready)
    return ready


def test_a_warm_cache_starts_no_warm_up(cache):
    cache |= {"dialect", "hgam_fly.runtime.numpy_actor._hgam_one", "hgam_fly.safety.cbf._fill_rows",
              "hgam_fly.sim.autopilot.autopilot_tick"}
    assert not warm.plan(3, "hgam", safety=True).any
    assert not warm.plan(254, "hgam", safety=True).any


def test_a_cold_cache_prepares_what_the_run_flies_with(cache):
    team = warm.plan(3, "hgam", safety=True)
    # a team runs its autopilot interpreted: nothing to compile there
    assert (team.dialect, team.autopilot, team.actor, team.safety) == (True, False, True, True)
    big = warm.plan(autopilot.INTERPRETED_MAX_VEHICLES + 1, "greedy", safety=False)
    assert (big.dialect, big.autopilot, big.actor, big.safety) == (True, True, False, False)
    cache.add("dialect")
    assert not warm.plan(3, "greedy", safety=False).any


def test_the_warm_up_process_takes_the_run_and_ignores_a_policy_it_cannot_load(cache):
    cache |= {"dialect", "hgam_fly.safety.cbf._fill_rows"}
    warm.main(["--vehicles", "3", "--policy", "no-such-policy"])      # (the agents report it)
