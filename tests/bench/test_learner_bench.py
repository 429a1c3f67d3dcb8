"""Smoke test of the learner benchmark: every algorithm runs small and every phase is accounted for."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from hgam_fly.bench.learner_bench import PHASES, format_learner_bench, run_learner_bench


@pytest.mark.parametrize("algo", ["hgam", "maac"])
def test_learner_bench_reports_rate_and_phases(algo):
    result = run_learner_bench(algo, batch=16, updates=5, buffer=256)
    assert (result["algo"], result["batch"], result["updates"], result["team"]) == (algo, 16, 5, "2m1c")
    assert result["updates_per_s"] > 0
    assert set(result["phase_s"]) == set(PHASES)
    # every phase was seen, and the fractions share out the whole
    assert all(result["phase_s"][p] > 0 for p in PHASES)
    assert sum(result["phase_fraction"].values()) == pytest.approx(1.0)
    # the phases cover the timed loop (the rest is loop overhead)
    assert sum(result["phase_s"].values()) <= 5 / result["updates_per_s"] * 1.001
    text = format_learner_bench(result)
    assert "updates/s" in text and all(p in text for p in PHASES)
