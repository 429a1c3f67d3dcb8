"""The compile helpers: the collector paused while kernels compile, one collection after; blocks
that one process at a time enters; kernels run from their Python source; inner kernels, compiled
without a CPython wrapper."""

from __future__ import annotations

import gc
import math
import os
import pickle
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
from numba import njit

from hgam_fly.compiling import collector_paused, compiling_once, inner_kernel, interpreted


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


@inner_kernel
def _scaled(x, k):
    return k * x + 1.0


@inner_kernel
def _scaled_rows(xy, out):
    for i in range(xy.shape[0]):
        out[i] = _scaled(xy[i, 0], xy[i, 1])


@njit
def _outer(xy, out):
    _scaled_rows(xy, out)
    return out.sum()


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_the_collector_is_off_inside_and_collects_the_cycles_after():
    assert gc.isenabled()
    with collector_paused():
        assert not gc.isenabled()
        _Cycle()                       # unreachable at once, but only a collection frees a cycle
        inside = sum(type(o) is _Cycle for o in gc.get_objects())     # (type(): a dead weak proxy raises)
    assert gc.isenabled()
    assert inside == 1
    assert not any(type(o) is _Cycle for o in gc.get_objects())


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


def test_an_inner_kernel_compiles_into_its_caller_and_runs_its_source_when_python_calls_it():
    xy = np.array([[3.0, 4.0], [0.1, 3.0], [-2.0, 0.5]])
    expected = [13.0, 0.1 * 3.0 + 1.0, 0.0]       # k * x + 1, worked out by hand (0.5 * -2 + 1 = 0)
    out = np.zeros(3)
    assert _outer(xy, out) == sum(expected)
    np.testing.assert_array_equal(out, expected)
    assert _scaled_rows.signatures        # compiled (or loaded from the disk cache) as the caller's callee
    # from Python: the source runs (a native call without a wrapper would crash the process)
    py_out = np.zeros(3)
    _scaled_rows(xy, py_out)
    np.testing.assert_array_equal(py_out, out)
    assert type(_scaled(2.0, 3.0)) is float and _scaled(2.0, 3.0) == 7.0
    assert pickle.loads(pickle.dumps(_scaled_rows)) is _scaled_rows       # pickled by reference
    assert _scaled.__name__ == "_scaled" and _scaled.__module__ == __name__


def test_a_caller_of_inner_kernels_is_loaded_from_the_disk_cache_by_the_next_process(tmp_path):
    (tmp_path / "kern.py").write_text(textwrap.dedent("""
        from numba import njit
        from hgam_fly.compiling import inner_kernel

        @inner_kernel
        def helper(x):
            return 2.0 * x

        @njit(cache=True)
        def top(x):
            return helper(x) + 1.0
    """))
    probe = "import kern; print(kern.top(3.0), len(kern.top.stats.cache_hits), len(kern.helper.signatures))"
    runs = [subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, check=True,
                           env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}).stdout.split()
            for _ in range(2)]
    assert runs[0] == ["7.0", "0", "1"]          # compiled, the helper with it
    assert runs[1] == ["7.0", "1", "0"]          # loaded: nothing compiled, the helper's code inside
