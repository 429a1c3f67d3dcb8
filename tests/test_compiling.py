"""The compile helpers: the collector paused while kernels compile, one collection after."""

from __future__ import annotations

import gc

from hgam_fly.compiling import collector_paused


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
