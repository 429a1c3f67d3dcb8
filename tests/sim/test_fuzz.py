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


@pytest.mark.slow
def test_fuzzing_never_stops_a_vehicle_and_every_drop_is_counted():
    from hgam_fly.sim.fleet import Fleet

    out = run_fuzz(5_000, seed=1, check_every=500, fleet_factory=Fleet, base_port=free_base_port(2))
    assert not out["crashed"] and out["alive"]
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
