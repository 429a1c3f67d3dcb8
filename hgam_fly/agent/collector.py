"""Python's cyclic garbage collector run between decisions, never inside one.

A collection pauses the interpreter: a young one for tens of microseconds, an old one, with
numpy, numba and CasADi's objects to traverse, for milliseconds. Left to itself the collector
starts whenever allocations cross its threshold, which on a flying agent is in the middle of a
decision about one time in a few hundred: that is the decision latency's tail. So, for the
mission:

    collector = IdleCollector()
    collector.start()        # collect once, freeze what start-up made (never traversed again), disable
    ...                      # each period: decide and send the setpoint, then
    collector.idle()         # collect what the period left, generation by generation
    collector.stop()         # back to the interpreter's automatic collection

``idle`` keeps the interpreter's own schedule (a young collection once 700 allocations are
pending, a middle one every 10 young ones, an old one every 10 middle ones), only moved to the
time after the setpoint has gone out.
"""

from __future__ import annotations

import gc

YOUNG_THRESHOLD, MIDDLE_EVERY, OLD_EVERY = gc.get_threshold()   # the interpreter's own (700, 10, 10)


class IdleCollector:
    """The cyclic collector of this process, run only when :meth:`idle` is called."""

    def __init__(self) -> None:
        self.active = False
        self.collections = [0, 0, 0]           # how many of each generation idle() ran
        self._young = self._middle = 0

    def start(self) -> None:
        if self.active:
            return
        gc.collect()
        gc.freeze()        # start-up's objects go to the permanent generation: no collection walks them
        gc.disable()
        self.active = True

    def idle(self) -> None:
        """Collect if enough is pending; call where a pause costs nothing (after a setpoint)."""
        if not self.active or gc.get_count()[0] < YOUNG_THRESHOLD:
            return
        generation = 0
        self._young += 1
        if self._young >= MIDDLE_EVERY:
            self._young, generation = 0, 1
            self._middle += 1
            if self._middle >= OLD_EVERY:
                self._middle, generation = 0, 2
        gc.collect(generation)
        self.collections[generation] += 1

    def stop(self) -> None:
        if not self.active:
            return
        self.active = False
        gc.enable()
        gc.unfreeze()
