"""Numba's compilation made visible: the first run after an install compiles the kernels it needs
(tens of seconds) into numba's disk cache; later runs load them in milliseconds.

    with compile_notes(console):        # a status line while kernels compile, a summary after
        world = MissionWorld(...)

    cached("hgam_fly.sim.autopilot", "autopilot_tick")   # is this kernel in the disk cache?

    with collector_paused():            # a process that compiles: one garbage collection at the end
        warm_up()

    with compiling_once("encoders"):    # processes that would compile the same kernels: one does
        Perception(...).observe()

    rules = interpreted(_rules_env, keep=("collect",))  # a kernel run from its Python source

    @inner_kernel                       # called by other kernels only: no CPython wrapper to compile
    def _clip(x, lo, hi): ...

Nothing is printed when nothing compiles, so a run with a warm cache looks as it always did.
"""

from __future__ import annotations

import functools
import gc
import importlib
import os
import tempfile
import threading
import time
import types
from collections.abc import Callable, Collection, Iterator
from contextlib import contextmanager
from typing import Any

FIRST_RUN_NOTE = "first run after an install: compiling numba kernels into its cache (later runs load them)"


def cached(module: str, kernel: str) -> bool:
    """Whether numba's disk cache holds compiled code for ``module.kernel`` (any signature)."""
    try:
        dispatcher = getattr(importlib.import_module(module), kernel)
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except Exception:       # no cache (cache=False, an unusual numba): say cold, the caller warms up
        return False


def interpreted(kernel: Callable, keep: Collection[str] = ()) -> Callable:
    """``kernel`` (a numba dispatcher) as a plain Python function running its source, and every
    numba kernel it calls through its module's globals interpreted the same way, except those
    named in ``keep`` (called compiled). Nothing to compile: for code that runs rarely enough
    (one world's collision check once a step) that compiling it costs a first run more than
    interpreting it costs every run. The same numbers where the source uses arithmetic, ``abs``,
    ``min``/``max`` and ``math.sqrt``; not ``x ** 2`` (numba multiplies, Python calls ``pow``) or
    ``math.hypot`` (Python rounds its own way): one ulp apart about once in a thousand calls."""
    return _interpreted(kernel, frozenset(keep), {})


def inner_kernel(fn: Callable) -> Any:
    """``@njit(cache=True)`` for a kernel that other kernels call, compiled without the CPython
    wrapper that lets Python call it: each argument's unboxing is code to type and lower, about a
    tenth of a second of a first run for a kernel with a dozen arrays. Called from Python, the
    kernel runs its source (with :func:`interpreted`'s numbers, the inner kernels it calls
    included), as a rare call (a mode change, a test) can afford.

    Numba's ``inline="always"`` types the callee again at every call site: dearer than a call
    for a helper called from several places (LLVM inlines a small callee anyway)."""
    kernel = _inner_dispatcher_class()(fn, targetoptions={"nopython": True, "no_cpython_wrapper": True})
    kernel.enable_caching()
    return kernel


@functools.cache
def _inner_dispatcher_class() -> type:
    from numba.core.registry import CPUDispatcher

    class InnerKernel(CPUDispatcher):
        """A numba dispatcher whose Python calls run the Python source: compiled without a
        CPython wrapper, a native call from Python would crash the process."""

        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            return self.py_func(*args, **kwargs)

    InnerKernel.__module__, InnerKernel.__qualname__ = __name__, "InnerKernel"   # pickled by reference
    return InnerKernel


def __getattr__(name: str) -> Any:
    if name == "InnerKernel":       # (numba imported only where a kernel is made or unpickled)
        return _inner_dispatcher_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _interpreted(kernel: Callable, keep: frozenset[str], done: dict[int, Callable]) -> Callable:
    if id(kernel) in done:                      # (a callee reached twice: one copy)
        return done[id(kernel)]
    source = kernel.py_func
    scope = dict(source.__globals__)
    fn = types.FunctionType(source.__code__, scope, source.__name__, source.__defaults__, source.__closure__)
    fn.__doc__, fn.__qualname__, fn.__wrapped__ = source.__doc__, source.__qualname__, source
    done[id(kernel)] = fn
    for name in _global_names(source.__code__):
        value = scope.get(name)
        if name not in keep and hasattr(value, "py_func") and hasattr(value, "overloads"):   # a numba kernel
            scope[name] = _interpreted(value, keep, done)
    return fn


def _global_names(code: types.CodeType) -> set[str]:
    """The global names ``code`` and the code nested in it (comprehensions, lambdas) may read."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names


@contextmanager
def compiling_once(name: str, wait: bool = True) -> Iterator[bool]:
    """Across processes, one at a time inside blocks of the same ``name`` (an exclusive lock on a
    file in the temporary folder, released when the block ends or its process dies); yields
    whether this process holds it.

    On a first run several processes warm up at once, and two that reach the same kernels would
    each compile them, a core's time lost. With the block around a warm-up, the second waits for
    the first and then loads its kernels from numba's disk cache; with ``wait=False`` it goes on
    at once (yielding False) to other work, for a warm-up it only helps with. With a warm cache
    the lock is free and costs microseconds. Where the platform has no ``fcntl``, no lock: every
    block runs (yielding True)."""
    try:
        import fcntl
    except ImportError:             # (Windows) every process compiles what it needs
        yield True
        return
    path = os.path.join(tempfile.gettempdir(), f"hgam-fly-compiling-{name}-{os.getuid()}.lock")
    with open(path, "a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@contextmanager
def collector_paused() -> Iterator[None]:
    """Python's garbage collector off inside the block, and one full collection after it.

    Numba's compiler leaves cyclic garbage by the hundred thousand objects; the collector, left on,
    walks the growing heap again and again (about a tenth of a compile's CPU time). One collection
    at the end costs a third of that, for some 50 MB held meanwhile. Nested blocks collect once,
    at the outermost end; a collector that was off stays off."""
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()
            gc.collect()


@contextmanager
def compile_notes(console, label: str = "") -> Iterator[list[tuple[str, float]]]:
    """Show each kernel numba compiles inside the block (name, seconds) on ``console`` (a rich
    Console); yields the list of (kernel, seconds) compiled at top level."""
    from numba.core import event

    done: list[tuple[str, float]] = []
    state = {"depth": 0, "t0": 0.0, "status": None, "name": "", "started": None}
    lock = threading.Lock()

    class _Listener(event.Listener):
        def on_start(self, ev) -> None:
            with lock:
                state["depth"] += 1
                if state["depth"] != 1:
                    return
                dispatcher = (ev.data or {}).get("dispatcher")
                state["name"] = getattr(getattr(dispatcher, "py_func", None), "__qualname__", "kernel")
                state["t0"] = time.perf_counter()
                if state["started"] is None:
                    state["started"] = state["t0"]
                    console.print(f"[dim]{label}{FIRST_RUN_NOTE}[/dim]", highlight=False)
                    state["status"] = console.status("")
                state["status"].update(f"compiling {state['name']} ({len(done)} done)")
                state["status"].start()

        def on_end(self, ev) -> None:
            with lock:
                state["depth"] -= 1
                if state["depth"] == 0:
                    done.append((state["name"], time.perf_counter() - state["t0"]))
                    state["status"].stop()     # shown only while a kernel compiles

    listener = _Listener()
    event.register("numba:compile", listener)
    try:
        yield done
    finally:
        event.unregister("numba:compile", listener)
        if state["status"] is not None:
            total = time.perf_counter() - state["started"]
            spent = sum(t for _, t in done)
            console.print(f"[dim]{label}compiled {len(done)} kernels ({spent:.0f} s of {total:.0f} s); cached for "
                          "the next run[/dim]", highlight=False)
