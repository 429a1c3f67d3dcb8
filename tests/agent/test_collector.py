"""The idle collector: no automatic collection during the mission, cycles freed by idle()."""

import gc
import weakref

import pytest

from hgam_fly.agent.collector import MIDDLE_EVERY, OLD_EVERY, YOUNG_THRESHOLD, IdleCollector


class _Node:
    def __init__(self):
        self.me = self       # a reference cycle: only the cyclic collector frees it


@pytest.fixture
def collector():
    c = IdleCollector()
    yield c
    c.stop()


def test_start_disables_and_stop_restores(collector):
    assert gc.isenabled()
    collector.start()
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    collector.stop()
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_cycles_wait_for_idle_then_are_freed(collector):
    collector.start()
    refs = [weakref.ref(_Node()) for _ in range(YOUNG_THRESHOLD + 10)]   # enough allocations to be due
    assert all(r() is not None for r in refs)          # nothing collected them on its own
    collector.idle()
    assert all(r() is None for r in refs)
    assert collector.collections == [1, 0, 0]


def test_idle_does_nothing_below_the_threshold(collector):
    collector.start()
    gc.collect()          # count back to zero
    node = weakref.ref(_Node())
    collector.idle()
    assert node() is not None and collector.collections == [0, 0, 0]


def test_the_interpreters_schedule_of_generations(collector):
    """10 young collections make a middle one, 10 middle ones an old one (700, 10, 10)."""
    collector.start()
    for _ in range(MIDDLE_EVERY * OLD_EVERY):
        _ = [_Node() for _ in range(YOUNG_THRESHOLD + 1)]
        collector.idle()
    young, middle, old = collector.collections
    assert (young, middle, old) == (MIDDLE_EVERY * OLD_EVERY - OLD_EVERY, OLD_EVERY - 1, 1)
