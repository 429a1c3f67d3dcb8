"""Smoke test of the learner benchmark: every learner runs small and every phase is accounted for."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from hgam_fly.bench.learner_bench import (
    GRAPH_PHASES,
    PHASES,
    REFERENCE_GFLOP,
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


def test_the_reference_step_counts_as_its_three_layers_by_hand():
    # 256 rows: forward and weight gradients 2 x (148*256 + 256*256 + 256*2) = 207,872 multiply-adds,
    # input gradients of the last two layers 66,048 (the first layer's input needs none); 2 FLOP each
    assert REFERENCE_GFLOP == pytest.approx(2 * 256 * (207_872 + 66_048) / 1e9)
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    net = torch.nn.Sequential(torch.nn.Linear(148, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256),
                              torch.nn.ReLU(), torch.nn.Linear(256, 2))
    with FlopCounterMode(display=False) as counter:
        ((net(torch.randn(256, 148)) - torch.randn(256, 2)) ** 2).mean().backward()
    assert counter.get_total_flops() / 1e9 == pytest.approx(REFERENCE_GFLOP)


def test_an_updates_arithmetic_grows_with_the_batch_and_bounds_the_ratio():
    small = run_learner_bench("hgam", batch=16, updates=2, buffer=256)
    large = run_learner_bench("hgam", batch=64, updates=2, buffer=256)
    assert large["gflop_per_update"] == pytest.approx(4 * small["gflop_per_update"], rel=1e-6)
    result = with_reference(lambda: {**large, "updates_per_s": 10.0}, seconds=0.2)
    ceiling = result["reference_gflop_per_s"] / large["gflop_per_update"] / result["reference_steps_per_s"]
    assert result["vs_reference_at_reference_rate"] == pytest.approx(ceiling)
    assert "GFLOP per update" in format_learner_bench(result)
