"""Smoke test of the environment benchmark: it runs small and reports every figure."""

from __future__ import annotations

from hgam_fly.bench.env_bench import format_bench, run_env_bench


def test_env_bench_reports_every_figure():
    result = run_env_bench(num_envs=8, steps=5, with_vmas=False)
    assert set(result) == {"env_steps_per_s", "num_envs", "steps", "vmas_env_steps_per_s", "ratio_vs_vmas",
                           "env_memory_mib", "rss_mib", "profile", "cpu_threads"}
    assert (result["num_envs"], result["steps"], result["profile"]) == (8, 5, "paper-2m1c")
    assert result["vmas_env_steps_per_s"] is None and result["ratio_vs_vmas"] is None
    for key in ("env_steps_per_s", "env_memory_mib", "rss_mib", "cpu_threads"):
        assert result[key] > 0, key
    # the process holds at least the env's own arrays
    assert result["rss_mib"] > result["env_memory_mib"]
    text = format_bench(result)
    assert "env-steps/s" in text and "not measured" in text
