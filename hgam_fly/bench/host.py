"""The host's speed at the moment: a fixed pure-Python workload timed beside a benchmark.

    ms = python_reference_ms()        # best of 3, ~0.1 s on a 2.6 GHz core

The simulator's benchmarks are interpreter-bound, and a shared host's speed moves (by up to 2x
within minutes on a cloud VM). Timed before and after, this number says how fast the machine
was while the figures beside it were taken: two runs compare where it agrees.
"""

from __future__ import annotations

import time

REFERENCE_ITERATIONS = 2_000_000


def _workload(n: int) -> int:
    acc = 0
    for k in range(n):
        acc = (acc + k * 7) & 0xFFFF
    return acc


def python_reference_ms(repeats: int = 3) -> float:
    """Milliseconds of the fixed loop (:data:`REFERENCE_ITERATIONS` additions), best of ``repeats``."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        _workload(REFERENCE_ITERATIONS)
        best = min(best, time.perf_counter() - t0)
    return best * 1e3
