"""A first run's shared kernels: each compiled by one process, the first free one, and loaded by
the process that needs it once its compiler is done."""

from __future__ import annotations

import os
import threading
import time

import pytest

from hgam_fly.agent import warmup
from hgam_fly.compiling import compiling_once


@pytest.fixture
def items(monkeypatch):
    """Three shared items of this test's own (lock names unique to the run): none cached."""
    tag = f"test-warmup-{os.getpid()}-{time.monotonic_ns()}"
    calls: list[str] = []
    shared = {f"{tag}-{k}": ("", "", lambda p, w, a, k=k: calls.append(k)) for k in ("big", "mid", "small")}
    monkeypatch.setattr(warmup, "SHARED", shared)
    monkeypatch.setattr(warmup, "_done", lambda module, kernel: False)
    return list(shared), calls


def test_each_free_item_is_compiled_and_one_another_process_holds_is_left_to_it(items):
    names, calls = items
    held, release = threading.Event(), threading.Event()

    def other_process() -> None:          # (its own open of the lock file, as a process has)
        with compiling_once(names[1]):
            held.set()
            release.wait(5.0)

    t = threading.Thread(target=other_process)
    t.start()
    held.wait(5.0)
    try:
        warmup.compile_shared("paper-2m1c", skip=(names[2],))
    finally:
        release.set()
        t.join()
    assert calls == ["big"]               # "mid" was the other's, "small" skipped


def test_need_waits_for_whoever_compiles_the_item_then_loads_it(items):
    names, calls = items
    held = threading.Event()
    order: list[str] = []

    def other_process() -> None:
        with compiling_once(names[0]):
            held.set()
            time.sleep(0.3)
            order.append("compiled elsewhere")

    t = threading.Thread(target=other_process)
    t.start()
    held.wait(5.0)
    warmup.need(names[0], "paper-2m1c")
    order.append("loaded here")
    t.join()
    assert order == ["compiled elsewhere", "loaded here"] and calls == ["big"]


def test_the_shared_items_name_real_kernels():
    import importlib

    for name, (module, kernel, warm) in warmup.SHARED.items():
        if module:
            assert hasattr(importlib.import_module(module), kernel), name
        assert callable(warm)
