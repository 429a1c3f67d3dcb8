"""Shared by the MAVSDK tests: a simulated fleet in real time with the real MAVSDK client connected
to vehicle 0 over UDP on 127.0.0.1, and a wait with a timeout that names what did not happen."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from tests.sim.fakes import free_base_port


def until(predicate, timeout_s: float, what: str, poll_s: float = 0.05):
    """``predicate()``'s first truthy value within ``timeout_s``; AssertionError naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"{what} did not happen within {timeout_s} s")


@contextmanager
def mavsdk_vehicle(n_vehicles: int = 1, max_wall_s: float = 150.0) -> Iterator[tuple]:
    """(simulator, MAVSDK system of vehicle 0) while a real-time simulator of ``n_vehicles`` runs."""
    from mavsdk import ComponentType, Configuration, Mavsdk

    from hgam_fly.sim.fleet import Fleet
    from hgam_fly.sim.runner import SimConfig, Simulator

    base = free_base_port(n_vehicles)
    cfg = SimConfig(realtime=True, base_port=base, bind_base_port=base + 2000)
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    with Simulator(Fleet(n_vehicles), cfg) as sim:
        thread = sim.start_background(max_wall_s=max_wall_s)
        try:
            drone.add_any_connection(f"udpin://127.0.0.1:{base}")
            system = drone.first_autopilot(10.0)
            assert system is not None and system.get_system_id() == 1
            yield sim, system
        finally:
            drone.destroy()
            sim.stop()
            thread.join(10.0)
