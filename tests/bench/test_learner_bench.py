"""Smoke test of the learner benchmark: every learner runs small and every phase is accounted for."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from hgam_fly.bench.learner_bench import (
    GRAPH_PHASES,
    PHASES,
    format_learner_bench,
    run_learner_bench,
    with_reference,
)


@pytest.mark.parametrize(("algo", "layout", "phases"), [("hgam", "set", GRAPH_PHASES), ("hgam", "slots", PHASES),
                                                        ("maac", "slots", PHASES)])
def test_learner_bench_reports_rate_and_phases(algo, layout, phases):
    result = run_learner_bench(algo, batch=16, updates=5, buffer=256, layout=layout)
    assert (result["algo"], result["batch"], result["updates"], result["team"]) == (algo, 16, 5, "2m1c")
    assert (result["layout"], result["device"]) == (layout, "cpu")
    assert result["updates_per_s"] > 0
    assert set(result["phase_s"]) == set(phases)
    # every phase was seen, and the fractions share out the whole
    assert all(result["phase_s"][p] > 0 for p in phases)
    assert sum(result["phase_fraction"].values()) == pytest.approx(1.0)
    # the phases cover the timed loop (the rest is loop overhead)
    assert sum(result["phase_s"].values()) <= 5 / result["updates_per_s"] * 1.001
    text = format_learner_bench(result)
    assert "updates/s" in text and all(p in text for p in phases)


def test_the_reference_workload_is_timed_beside_the_learner():
    result = with_reference(lambda: {"updates_per_s": 10.0, "phase_s": {}}, seconds=0.2)
    before, after = result["reference_before_after"]
    assert before > 0 and after > 0
    assert result["reference_steps_per_s"] == pytest.approx(0.5 * (before + after))
    assert result["vs_reference"] == pytest.approx(10.0 / result["reference_steps_per_s"])
