"""Random and mutated frames at a vehicle: no crash, it keeps answering, every drop is counted.
(The full 100 000-frame run is ``hgam_fly.bench.link_bench.run_fuzz``.)"""

from __future__ import annotations

import pytest

from hgam_fly.bench.link_bench import FrameFuzzer, run_fuzz
from tests.sim.fakes import free_base_port


def test_the_fuzzer_is_deterministic_and_mixes_kinds():
    a, b = FrameFuzzer(seed=3), FrameFuzzer(seed=3)
    frames = [a.frame() for _ in range(300)]
    assert frames == [b.frame() for _ in range(300)]
    assert sum(f[:1] not in (b"\xfd", b"\xfe") for f in frames) > 20      # junk starts
    assert sum(f[:1] == b"\xfe" for f in frames) > 3                      # MAVLink 1


def _mavsdk_upload(endpoint) -> list[int]:
    """Upload three waypoints with the real MAVSDK client to ``endpoint``; the commands it then holds."""
    import math

    mavsdk = pytest.importorskip("mavsdk", minversion="4")
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan

    drone = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        drone.add_any_connection(f"udpout://{endpoint.bound[0]}:{endpoint.bound[1]}")
        system = drone.first_autopilot(10.0)
        nan = math.nan
        Mission(system).upload_mission(MissionPlan([
            MissionItem(47.3979 + 1e-4 * k, 8.5457, 10.0, nan, True, nan, nan, MissionItem.CameraAction.NONE,
                        nan, nan, nan, nan, nan, MissionItem.VehicleAction.NONE) for k in range(3)]))
    finally:
        drone.destroy()
    return [it.command for it in endpoint.mission.items]


@pytest.mark.slow
def test_fuzzing_never_stops_a_vehicle_and_every_drop_is_counted():
    from hgam_fly.sim.fleet import Fleet

    out = run_fuzz(5_000, seed=1, check_every=500, fleet_factory=Fleet, base_port=free_base_port(2),
                   after=_mavsdk_upload)
    assert not out["crashed"] and out["alive"]
    # the mission state machine met lying counts, items out of order, other plan types and refused
    # items, and a valid upload right after the fuzz is held, by our client and by MAVSDK's
    m = out["mission"]
    assert m["uploads_refused"] > 0 and m["items_ignored"] > 0 and m["other_types_refused"] > 0
    assert out["mission_upload_ok"] and out["after"] == [16, 16, 16]
    assert out["pings_answered"] == out["pings_sent"] == 10
    c = out["counters"]
    assert out["received"] == out["sent"] + out["control"]                # none lost: all read
    assert c["handler_errors"] == 0 and c["tx_errors"] == 0
    # every kind of bad input was met and counted
    for key in ("rx_bad_prefix", "rx_bad_crc", "rx_truncated", "rx_malformed", "rx_unknown_msgid",
                "rx_other_target", "setpoints_rejected", "params_rejected"):
        assert c[key] > 0, key
    assert out["dropped"] == sum(c[k] for k in (
        "rx_bad_prefix", "rx_bad_crc", "rx_truncated", "rx_malformed", "rx_unknown_msgid", "rx_unsigned_rejected",
        "rx_bad_signature", "rx_other_target", "rx_loopback", "setpoints_rejected", "params_rejected"))
