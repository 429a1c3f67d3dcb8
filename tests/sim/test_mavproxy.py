"""MAVProxy, the ground station of many PX4 and ArduPilot users, loads waypoints into a simulated
vehicle with its own ``wp load`` (a QGC WPL 110 file), over real UDP on 127.0.0.1."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest

pytest.importorskip("MAVProxy")

from tests.sim.fakes import free_base_port

WAYPOINTS = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t0\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.3980\t8.5457\t10\t1
3\t0\t3\t16\t2\t0\t0\t0\t47.3981\t8.5459\t12\t1
"""


@pytest.mark.slow
def test_mavproxy_wp_load_uploads_a_mission(tmp_path):
    from hgam_fly.sim.fleet import Fleet
    from hgam_fly.sim.runner import SimConfig, Simulator

    exe = shutil.which("mavproxy.py")
    if exe is None:
        pytest.skip("mavproxy.py is not on PATH")
    wp = tmp_path / "mission.txt"
    wp.write_text(WAYPOINTS)
    base = free_base_port(1)
    cfg = SimConfig(realtime=True, base_port=base, bind_base_port=base + 2000)
    with Simulator(Fleet(1), cfg) as sim:
        thread = sim.start_background(max_wall_s=60.0)
        proc = subprocess.Popen([exe, f"--master=udpin:127.0.0.1:{base}", "--target-system=1",
                                 f"--state-basedir={tmp_path}", "--default-modules=wp,mode,link"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            held = sim.endpoints[0].mission.items
            deadline = time.monotonic() + 30.0
            time.sleep(4.0)                                   # MAVProxy finds the vehicle first
            proc.stdin.write(f"wp load {wp}\n")
            proc.stdin.flush()
            while len(held) < 4 and time.monotonic() < deadline:
                time.sleep(0.1)
                held = sim.endpoints[0].mission.items
        finally:
            proc.terminate()
            output = proc.communicate(timeout=20)[0]
            sim.stop()
            thread.join(10.0)
    assert "MISSION_ACK: TYPE_MISSION: ACCEPTED" in output, output[-2000:]
    assert [it.command for it in held] == [16, 22, 16, 16]
    assert held[3].param1 == 2.0 and held[3].z == 12.0
    assert round(held[2].x) == 473980000 and round(held[2].y) == 85457000
