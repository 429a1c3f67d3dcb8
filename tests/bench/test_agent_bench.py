"""Smoke test of the one-core agent benchmark: it flies a few steps in process and reports each part."""

from __future__ import annotations

import pytest

pytest.importorskip("casadi")

from hgam_fly.bench.agent_bench import format_agent_bench, run_one_core_bench


def test_one_core_agent_bench_reports_every_agent_and_part():
    result = run_one_core_bench(policy="greedy", steps=20, cpu=None, idle_s=0.0)
    assert result["mode"] == "one core" and len(result["agents"]) == 3
    for a in result["agents"]:
        assert a["decisions"] == 20 - 5 and 0 < a["p50_ms"] <= a["p99_ms"] <= a["max_ms"]
        assert set(a["parts_p50_ms"]) == {"perception", "policy", "safety"}
    assert "all decisions: p50" in format_agent_bench(result)
