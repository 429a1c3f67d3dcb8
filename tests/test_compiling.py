"""The compile helpers: the collector paused while kernels compile, one collection after; blocks
that one process at a time enters; kernels run from their Python source."""

from __future__ import annotations

import gc
import math
import os
import threading
import time

import numpy as np
from numba import njit

from hgam_fly.compiling import collector_paused, compiling_once, interpreted


@njit
def _hyp(x, y):
    return math.sqrt(x * x + y * y)


@njit
def _half(x):
    return 0.5 * x


@njit
def _lengths(xy, out):
    for i in range(xy.shape[0]):
        out[i] = _hyp(xy[i, 0], xy[i, 1])
    return sum([_half(out[i]) for i in range(out.shape[0])])      # (a kernel called in a comprehension)


@njit
def _lengths_and_five(xy, out):
    return _lengths(xy, out) + _hyp(3.0, 4.0)


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_the_collector_is_off_inside_and_collects_the_cycles_after():
    assert gc.isenabled()
    with collector_paused():
        assert not gc.isenabled()
        _Cycle()                       # unreachable at once, but only a collection frees a cycle
        inside = sum(isinstance(o, _Cycle) for o in gc.get_objects())
    assert gc.isenabled()
    assert inside == 1
    assert not any(isinstance(o, _Cycle) for o in gc.get_objects())


def test_nested_blocks_collect_at_the_outermost_end_and_an_off_collector_stays_off():
    with collector_paused():
        with collector_paused():
            pass
        assert not gc.isenabled()      # the inner block found it off: it leaves it off
    assert gc.isenabled()
    gc.disable()
    try:
        with collector_paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()


def _enter_together(names: list[str], hold_s: float = 0.2) -> list[tuple[int, str]]:
    """Threads that each open the lock file themselves (as processes do) and hold a block."""
    events: list[tuple[int, str]] = []
    start = threading.Barrier(len(names))

    def worker(k: int, name: str) -> None:
        start.wait()
        with compiling_once(name):
            events.append((k, "in"))
            time.sleep(hold_s)
            events.append((k, "out"))

    threads = [threading.Thread(target=worker, args=(k, n)) for k, n in enumerate(names)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10.0)
    return events


def test_blocks_of_one_name_run_one_at_a_time_and_other_names_do_not_wait():
    name = f"test-{os.getpid()}"
    one = _enter_together([name, name])
    assert [e[1] for e in one] == ["in", "out", "in", "out"]
    assert one[0][0] == one[1][0] != one[2][0] == one[3][0]
    two = _enter_together([f"{name}-a", f"{name}-b"])
    assert [e[1] for e in two] == ["in", "in", "out", "out"]


def test_an_interpreted_kernel_gives_the_compiled_numbers_and_compiles_only_what_it_keeps():
    xy = np.array([[3.0, 4.0], [1.0, 1.0], [0.1, 1e-3]])
    lengths = [5.0, math.sqrt(2.0), math.sqrt(0.1 * 0.1 + 1e-3 * 1e-3)]
    run = interpreted(_lengths_and_five, keep=("_half",))
    out = np.zeros(3)
    assert run(xy, out) == 0.5 * sum(lengths) + 5.0
    np.testing.assert_array_equal(out, lengths)
    # the callees it reaches, directly or from a comprehension, ran from their source; the kept one compiled
    assert not any(k.signatures for k in (_lengths_and_five, _lengths, _hyp)) and _half.signatures
    compiled_out = np.zeros(3)
    assert _lengths_and_five(xy, compiled_out) == run(xy, out)
    np.testing.assert_array_equal(out, compiled_out)
    assert run.__wrapped__ is _lengths_and_five.py_func
