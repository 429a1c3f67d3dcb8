"""Figures of the simulator's MAVLink side: fuzzing, lockstep speed, real-time loop jitter.

    print(format_link_bench({"fuzz": run_fuzz(100_000), "lockstep": run_lockstep_bench(),
                             "realtime": run_realtime_jitter_bench()}))

- :func:`run_fuzz`: ``n`` random and mutated frames at one vehicle over UDP (random bytes;
  valid frames of every message type with random payloads; mutated valid frames: bit flips,
  truncation, junk around them, wrong CRC, bad length or flags; unknown message ids; MAVLink 1;
  commands, setpoints and parameters with NaN/inf/huge values; frames to other systems). Every
  ``check_every`` frames the vehicle must answer a PING, and at the end a REQUEST_MESSAGE. Sent
  in bursts that the vehicle drains before the next one, so every datagram is accounted for.
- :func:`run_lockstep_bench`: a team (2m1c) on the lockstep clock, its scripted client
  (:class:`hgam_fly.sim.scripted.ScriptedLockstepClient`) in its own process answering every
  50 Hz step with a setpoint, polling for 300 µs after each input before it sleeps (as the
  clock does, ``SimConfig.lockstep_spin_s``); the figure is simulated time over wall time.
- :func:`run_realtime_jitter_bench`: 64 vehicles hovering on the real-time clock (100 Hz loop,
  the airframe's physics rate, 250 Hz for sih-quad, inside each step), every telemetry stream on
  (lasers and mission payload from fixed providers; the all-to-all team relay off), drained by a
  sink process; the figure is the p99 of how late each loop step starts.

The fleet is the real ``hgam_fly.sim.fleet.Fleet`` unless ``fleet_factory(n)`` is given.
Ports: a block from ``base_port`` (default 25540, away from PX4's and the simulator's defaults).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import random
import select
import socket
import struct
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hgam_fly.sim.fleet_api import FleetApi

BENCH_BASE_PORT = 25540
BENCH_BIND_BASE_PORT = 27540
_HOSTILE_FLOATS = (0.0, 1.0, -1.0, 0.5, 6.0, 3.0, 1e-45, -1e-30, 1e9, -1e9, 3.4e38, float("nan"), float("inf"),
                   float("-inf"))
_COMMANDS = (400, 22, 21, 20, 176, 511, 510, 512, 520, 519, 246, 300, 31000, 0, 65535)


def _default_fleet(n: int) -> FleetApi:
    from hgam_fly.sim.fleet import Fleet

    return Fleet(n)


# ---------------------------------------------------------------------------- frame generator

class FrameFuzzer:
    """Random and mutated MAVLink frames for the hgam dialect, deterministic for a seed."""

    def __init__(self, seed: int = 0, target_system: int = 1) -> None:
        from hgam_fly.link.dialect import load_dialect

        self.rng = random.Random(seed)
        self.m = load_dialect()
        self.target = target_system
        self.classes = sorted(self.m.mavlink_map.values(), key=lambda c: c.id)
        self.known_ids = {c.id for c in self.classes}
        self.mav = self.m.MAVLink(None, srcSystem=200, srcComponent=190)
        self._seq = 0

    def _x25(self, data: bytes) -> int:
        return self.m.x25crc(data).crc

    def frame_v2(self, msg_id: int, payload: bytes, crc_extra: int, sysid: int = 200, compid: int = 190,
                 incompat: int = 0) -> bytes:
        self._seq = (self._seq + 1) & 0xFF
        header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, self._seq, sysid, compid,
                             msg_id & 0xFFFF, (msg_id >> 16) & 0xFF)
        crc = self._x25(header[1:] + payload + bytes([crc_extra]))
        return header + payload + struct.pack("<H", crc)

    def frame_v1(self, msg_id: int, payload: bytes, crc_extra: int) -> bytes:
        self._seq = (self._seq + 1) & 0xFF
        header = struct.pack("<BBBBBB", 0xFE, len(payload), self._seq, 201, 190, msg_id & 0xFF)
        crc = self._x25(header[1:] + payload + bytes([crc_extra]))
        return header + payload + struct.pack("<H", crc)

    def random_valid(self) -> bytes:
        cls = self.rng.choice(self.classes)
        size = cls.unpacker.size
        payload = bytes(self.rng.getrandbits(8) for _ in range(size))
        return self.frame_v2(cls.id, payload, cls.crc_extra, sysid=self.rng.choice((200, 255, 7, 2)))

    def _f(self) -> float:
        return self.rng.choice(_HOSTILE_FLOATS) if self.rng.random() < 0.7 else self.rng.uniform(-1e4, 1e4)

    def targeted(self) -> bytes:
        """A well-formed message the vehicle acts on, with hostile values."""
        r, mav, t = self.rng, self.mav, self.rng.choice((self.target, self.target, 0, self.target + 1, 255))
        kind = r.randrange(11)
        if kind >= 6:
            return self.mission_frame(t)
        if kind == 0:
            msg = mav.command_long_encode(t, r.choice((1, 0, 100)), r.choice(_COMMANDS), r.randrange(256),
                                          *(self._f() for _ in range(7)))
        elif kind == 1:
            msg = mav.command_int_encode(t, 1, r.randrange(256), r.choice(_COMMANDS), 0, 0,
                                         *(self._f() for _ in range(4)), r.randrange(-2**31, 2**31),
                                         r.randrange(-2**31, 2**31), self._f())
        elif kind == 2:
            msg = mav.set_position_target_local_ned_encode(
                r.randrange(2**32), t, 1, r.choice((1, 8, 0, 7, 9, 255)), r.randrange(65536),
                *(self._f() for _ in range(11)))
        elif kind == 3:
            name = r.choice((b"COM_OF_LOSS_T", b"MPC_XY_VEL_MAX", b"MIS_TAKEOFF_ALT", b"GF_ACTION", b"NOPE",
                             bytes(r.getrandbits(8) for _ in range(16))))
            msg = mav.param_set_encode(t, 1, name, self._f(), r.choice((6, 9, 0, 200)))
        elif kind == 4:
            msg = mav.param_request_read_encode(t, 1, b"COM_OF_LOSS_T", r.choice((-1, 0, 5, 9999, -32768)))
        else:
            msg = mav.hgam_lockstep_encode(r.randrange(2**63), r.randrange(2**32), r.randrange(2**32), t)
        return msg.pack(mav)

    def mission_frame(self, t: int) -> bytes:
        """A mission-protocol message with hostile content: counts that lie (0, huge, an upload
        then abandoned), items out of order, of every frame and command, NaN and out-of-range
        coordinates, requests past the end, other plan types, clears and set-currents mid-transfer."""
        r, mav = self.rng, self.mav
        kind = r.randrange(6)
        mtype = r.choice((0, 0, 0, 1, 2, 255, 7))
        if kind == 0:
            msg = mav.mission_count_encode(t, 1, r.choice((0, 1, 2, 3, 5, 499, 500, 501, 65535)), mtype)
        elif kind == 1:
            x = r.choice((0, 473977420, 2**31 - 1, -2**31, r.randrange(-2**31, 2**31)))
            y = r.choice((0, 85455940, 2**31 - 1, -2**31, r.randrange(-2**31, 2**31)))
            msg = mav.mission_item_int_encode(t, 1, r.choice((0, 1, 2, 3, r.randrange(65536))),
                                              r.choice((0, 1, 2, 3, 5, 6, 10, 11, 255)),
                                              r.choice((16, 19, 20, 21, 22, 93, 178, 183, 177, 0, 65535)),
                                              r.randrange(3), r.randrange(3), *(self._f() for _ in range(4)),
                                              x, y, self._f(), mtype)
        elif kind == 2:
            msg = mav.mission_item_encode(t, 1, r.randrange(6), r.choice((0, 3, 6, 2)), r.choice((16, 22, 178)),
                                          0, 1, *(self._f() for _ in range(7)), mtype)
        elif kind == 3:
            seq = r.choice((0, 1, 2, 65535, r.randrange(65536)))
            msg = r.choice((mav.mission_request_int_encode(t, 1, seq, mtype),
                            mav.mission_request_encode(t, 1, seq, mtype), mav.mission_request_list_encode(t, 1, mtype)))
        elif kind == 4:
            msg = r.choice((mav.mission_clear_all_encode(t, 1, mtype),
                            mav.mission_set_current_encode(t, 1, r.choice((0, 1, 65535))),
                            mav.mission_ack_encode(t, 1, r.randrange(256), mtype)))
        else:
            cmd = r.choice((300, 224))      # MISSION_START, DO_SET_MISSION_CURRENT
            msg = mav.command_long_encode(t, 1, cmd, 0, *(self._f() for _ in range(7)))
        return msg.pack(mav)

    def mutate(self, frame: bytes) -> bytes:
        r = self.rng
        b = bytearray(frame)
        kind = r.randrange(7)
        if kind == 0:
            for _ in range(r.randint(1, 5)):
                b[r.randrange(len(b))] ^= 1 << r.randrange(8)
        elif kind == 1:
            b = b[:r.randrange(1, len(b))]
        elif kind == 2:
            b = bytearray(r.getrandbits(8) for _ in range(r.randint(1, 20))) + b
        elif kind == 3:
            b[-1] ^= 0xFF  # wrong CRC
        elif kind == 4:
            if b[0] == 0xFD and len(b) > 2:
                b[1] = r.randrange(256)  # wrong length
        elif kind == 5:
            if b[0] == 0xFD and len(b) > 2:
                b[2] |= r.choice((1, 2, 0x80))  # claims a signature, or an unknown incompat flag
        else:
            b = b + bytearray(r.getrandbits(8) for _ in range(r.randint(1, 40)))
        return bytes(b)

    def unknown_id(self) -> bytes:
        while True:
            mid = self.rng.randrange(1, 1 << 24)
            if mid not in self.known_ids:
                break
        payload = bytes(self.rng.getrandbits(8) for _ in range(self.rng.randint(0, 60)))
        return self.frame_v2(mid, payload, self.rng.randrange(256))

    def frame(self) -> bytes:
        """One fuzz datagram (possibly several frames glued together)."""
        r = self.rng
        p = r.random()
        if p < 0.15:
            return bytes(r.getrandbits(8) for _ in range(r.randint(1, 300)))
        if p < 0.40:
            return self.random_valid()
        if p < 0.60:
            return self.targeted()
        if p < 0.85:
            return self.mutate(self.random_valid() if r.random() < 0.5 else self.targeted())
        if p < 0.92:
            return self.unknown_id()
        if p < 0.96:
            cls = r.choice([c for c in self.classes if c.id < 256 and c.unpacker.size <= 255])
            return self.frame_v1(cls.id, bytes(r.getrandbits(8) for _ in range(cls.unpacker.size)), cls.crc_extra)
        return b"".join(self.frame() for _ in range(r.randint(2, 4)))


# ---------------------------------------------------------------------------- fuzz

def run_fuzz(n: int = 100_000, seed: int = 0, burst: int = 200, check_every: int = 1000,
             fleet_factory: Callable[[int], FleetApi] | None = None, base_port: int = BENCH_BASE_PORT,
             max_wall_s: float = 600.0, after: Callable[[Any], Any] | None = None) -> dict[str, Any]:
    """Send ``n`` fuzz datagrams at vehicle 0 of a 2-vehicle fleet; see the module docstring.

    Returns ``sent``, ``control`` (the checks' datagrams), ``received`` (datagrams the vehicle
    read: all of them, sent + control), ``dropped`` (its drop counter),
    ``counters``, ``mission`` (the mission protocol's counters), ``pings_answered`` /
    ``pings_sent``, ``alive`` (answered the final request), ``mission_upload_ok`` (a valid
    three-item upload right after the fuzz, once a transfer it left open has given way, is
    accepted and held), ``after`` (what
    ``after(endpoint)`` returned: another client's check at vehicle 0's endpoint, e.g. a MAVSDK
    upload to ``endpoint.bound``, made while the simulator runs on its own), ``crashed`` (an
    exception escaped; it is re-raised), ``frames_per_s``. The counters are those of the fuzz
    and its checks, before the uploads after it.
    """
    from hgam_fly.errors import LinkTimeoutError
    from hgam_fly.link.client import VehicleLink
    from hgam_fly.sim.runner import SimConfig, Simulator

    fleet = (fleet_factory or _default_fleet)(2)
    cfg = SimConfig(realtime=True, base_port=base_port, bind_base_port=base_port + 2000)
    fuzzer = FrameFuzzer(seed)
    out: dict[str, Any] = {"sent": 0, "pings_sent": 0, "pings_answered": 0, "alive": False, "crashed": False}
    # One thread drives everything: send a burst, let the vehicle read it (service), step the
    # fleet now and then, check it still answers. No thread switching, and no datagram is lost
    # to a full socket buffer, so every one is accounted for.
    with Simulator(fleet, cfg) as sim, VehicleLink(base_port) as link:
        ep = sim.endpoints[0]
        sim.start()
        link.wait_heartbeat(2.0)
        fuzz_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        fuzz_sock.bind(("127.0.0.1", 0))
        start = time.perf_counter()
        sent = control = 0

        def drain(expected: int) -> None:
            for _ in range(1000):
                if ep.counters.rx_datagrams >= expected:
                    return
                sim.service(0.01)

        try:
            while sent < n and time.perf_counter() - start < max_wall_s:
                k = min(burst, n - sent)
                for _ in range(k):
                    fuzz_sock.sendto(fuzzer.frame(), ep.bound)
                sent += k
                drain(sent + control)
                sim.tick()
                if sent // check_every != (sent - k) // check_every:
                    out["pings_sent"] += 1
                    seq = out["pings_sent"] & 0xFFFFFFFF
                    link.send(link.mav.ping_encode(int(time.time() * 1e6), seq, 0, 0))
                    control += 1
                    drain(sent + control)
                    try:
                        link.wait_message("PING", 1.0, lambda p, s=seq: p.seq == s)
                        out["pings_answered"] += 1
                    except LinkTimeoutError:
                        pass
            wall = time.perf_counter() - start
            m = link.dialect
            link.send(link.mav.command_long_encode(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                   m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
            control += 1
            drain(sent + control)
            try:
                link.wait_message("AUTOPILOT_VERSION", 1.0)
                out["alive"] = True
            except LinkTimeoutError:
                out["alive"] = False
            c = ep.counters
            out.update(sent=sent, control=control, received=c.rx_datagrams, dropped=c.dropped,
                       counters=c.as_dict(), mission=ep.mission.counters.as_dict(),
                       frames_per_s=sent / wall if wall > 0 else float("nan"))
            out["mission_upload_ok"], out["after"] = _upload_after_fuzz(sim, link, after)
        except Exception:
            out["crashed"] = True
            raise
        finally:
            fuzz_sock.close()
    return out


def _upload_after_fuzz(sim: Any, link: Any, after: Callable[[Any], Any] | None) -> tuple[bool, Any]:
    """A valid mission upload over ``link`` (and ``after(endpoint)``) with the simulator serviced by a
    thread of its own meanwhile; True when vehicle 0 then holds exactly those three items."""
    import threading

    from hgam_fly.errors import LinkError
    from hgam_fly.link.mission_client import MissionItemInt, upload_mission

    ep = sim.endpoints[0]
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            sim.service(0.005)
            sim.tick()
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    items = [MissionItemInt.takeoff(10.0), MissionItemInt.waypoint(47.3979, 8.5457, 10.0, hold_s=1.0),
             MissionItemInt.return_to_launch()]
    # a transfer the fuzz left open refuses other stations until it has been silent for stale_s
    time.sleep(ep.mission.stale_s + 0.2)
    try:
        upload_mission(link, items)
        ok = [(it.command, it.x, it.y) for it in ep.mission.items] == [(i.command, i.x, i.y) for i in items]
    except LinkError:
        ok = False
    try:
        extra = after(ep) if after is not None else None
    finally:
        stop.set()
        thread.join(5.0)
    return ok, extra


# ---------------------------------------------------------------------------- lockstep

CLIENT_SPIN_S = 300e-6   # the scripted client polls this long before it sleeps, as one with its own core may


def _lockstep_client(ports: list[int], steps: int, ready: Any, result: Any) -> None:
    from hgam_fly.sim.scripted import ScriptedLockstepClient, ScriptedPlan

    with ScriptedLockstepClient(ports, plan=ScriptedPlan(steps=steps), spin_s=CLIENT_SPIN_S) as client:
        ready.set()
        stats = client.run(max_wall_s=300.0)
    result.put({"answered": stats.answered, "wall_s": stats.wall_s, "messages": stats.messages})


def run_lockstep_bench(team: str = "2m1c", steps: int = 3000, period_s: float = 0.02,
                       fleet_factory: Callable[[int], FleetApi] | None = None,
                       base_port: int = BENCH_BASE_PORT + 100, separate_process: bool = True) -> dict[str, Any]:
    """Lockstep speed of ``team`` with a scripted 50 Hz client (see the module docstring)."""
    from hgam_fly.profile import parse_team
    from hgam_fly.sim.runner import SimConfig, Simulator
    from hgam_fly.sim.scripted import ScriptedLockstepClient, ScriptedPlan

    n = parse_team(team).size
    factory = fleet_factory or _default_fleet
    factory(1).step(period_s)       # compile and warm the dynamics outside the timed run
    fleet = factory(n)
    cfg = SimConfig(realtime=False, period_s=period_s, base_port=base_port, bind_base_port=base_port + 2000)
    ports = [base_port + i for i in range(n)]
    with Simulator(fleet, cfg) as sim:
        if separate_process:
            ctx = mp.get_context("fork")
            ready, result = ctx.Event(), ctx.Queue()
            proc = ctx.Process(target=_lockstep_client, args=(ports, steps, ready, result), daemon=True)
            proc.start()
            ready.wait(30.0)
            report = sim.run(duration_s=steps * period_s, max_wall_s=600.0)
            client = result.get(timeout=30.0)
            proc.join(10.0)
        else:
            with ScriptedLockstepClient(ports, plan=ScriptedPlan(steps=steps), spin_s=CLIENT_SPIN_S) as c:
                thread = sim.start_background(duration_s=steps * period_s, max_wall_s=600.0)
                stats = c.run(max_wall_s=600.0)
                thread.join(30.0)
                report = sim.result
                client = {"answered": stats.answered, "wall_s": stats.wall_s, "messages": stats.messages}
    # what the vehicles alone cost per step (a fresh fleet, so the run above is not disturbed)
    alone = factory(n)
    step_s = _time_fleet_step(alone, period_s, reps=200)
    per_step = report.wall_s / max(report.steps, 1)
    return {"team": team, "steps": report.steps, "sim_time_s": report.sim_time_s, "wall_s": report.wall_s,
            "realtime_factor": report.realtime_factor, "lockstep_timeouts": report.lockstep_timeouts,
            "client": client, "separate_process": separate_process, "client_spin_s": CLIENT_SPIN_S,
            "lockstep_spin_s": cfg.lockstep_spin_s,
            "dropped": sum(c["dropped"] for c in report.counters), "wall_per_step_us": per_step * 1e6,
            "fleet_step_us": step_s * 1e6, "fleet_bound_realtime_factor": period_s / step_s,
            "load_avg_1m": os.getloadavg()[0]}


# ---------------------------------------------------------------------------- real time

def _sink(ports: list[int], ready: Any, stop: Any) -> None:
    socks = []
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind(("127.0.0.1", p))
        s.setblocking(False)
        socks.append(s)
    ready.set()
    while not stop.is_set():
        readable, _, _ = select.select(socks, [], [], 0.1)
        for s in readable:
            for _ in range(1000):
                try:
                    s.recv(65535)
                except BlockingIOError:
                    break


def _hovering_fleet(n: int) -> FleetApi:
    """``n`` vehicles hovering 10 m up on a 5 m grid, armed and in Hold (so the controllers work)."""
    from hgam_fly.sim.fleet import Fleet

    side = int(np.ceil(np.sqrt(n)))
    grid = np.array([[5.0 * (k // side), 5.0 * (k % side), -10.0] for k in range(n)])
    return Fleet(n, start_ned_m=grid)


class _SyntheticPayload:
    """Fixed mission payload (5 PoIs in view) so that the HGAM_* streams run in the benchmark."""

    def __init__(self) -> None:
        from hgam_fly.mission.payload import PoiView

        self._pois = PoiView(ids=np.arange(5), pos=np.full((5, 2), 3.0), remaining=np.full(5, 0.5))

    def payload(self, i: int, time_s: float) -> Any:
        from hgam_fly.mission.payload import MissionPayload

        return MissionPayload(step=int(time_s * 2), pos_xy=(1.0, 2.0), energy_remaining=50.0, energy_charged=0.0,
                              energy_consumed=10.0, pois=self._pois)

    def shared_state(self, i: int, time_s: float) -> None:
        return None   # the relay is left out: all-to-all among 64 would be 40 000 messages/s


def _synthetic_lasers(i: int, time_s: float) -> Any:
    from hgam_fly.mission.payload import LaserScan

    return LaserScan(ranges_m=np.full(16, 20.0), increment_deg=22.5, max_m=40.0)


def run_realtime_jitter_bench(n_vehicles: int = 64, duration_s: float = 10.0, period_s: float = 0.01,
                              fleet_factory: Callable[[int], FleetApi] | None = None,
                              base_port: int = BENCH_BASE_PORT + 200, sink: bool = True) -> dict[str, Any]:
    """Loop jitter of ``n_vehicles`` on the real-time clock with every stream on (see the module
    docstring): by default they hover in Hold, with laser and mission-payload streams from fixed
    providers, drained by a sink process."""
    from hgam_fly.sim.runner import SimConfig, Simulator

    factory = fleet_factory or _hovering_fleet
    t0 = time.perf_counter()
    factory(1).step(period_s)       # compile and warm the dynamics outside the timed run
    warm_s = time.perf_counter() - t0
    fleet = factory(n_vehicles)
    cfg = SimConfig(realtime=True, period_s=period_s, base_port=base_port, bind_base_port=base_port + 2000)
    ports = [base_port + i for i in range(n_vehicles)]
    proc = None
    ctx = mp.get_context("fork")
    stop = ctx.Event()
    if sink:
        ready = ctx.Event()
        proc = ctx.Process(target=_sink, args=(ports, ready, stop), daemon=True)
        proc.start()
        ready.wait(30.0)
    try:
        with Simulator(fleet, cfg, payload=_SyntheticPayload(), lasers=_synthetic_lasers) as sim:
            report = sim.run(duration_s=duration_s)
            step_cost = _time_fleet_step(fleet, period_s)
            tx = sum(c["tx_messages"] for c in report.counters)
            tx_dgrams = sum(c["tx_datagrams"] for c in report.counters)
    finally:
        stop.set()
        if proc is not None:
            proc.join(10.0)
    lat = np.asarray(sim.clock.lateness_s) * 1e3
    return {"n_vehicles": n_vehicles, "period_ms": period_s * 1e3, "steps": report.steps,
            "lateness_p50_ms": report.lateness_p50_ms, "lateness_p99_ms": report.lateness_p99_ms,
            "lateness_max_ms": report.lateness_max_ms, "resyncs": report.resyncs,
            "late_over_5ms": int((lat > 5.0).sum()), "messages_per_s": tx / report.wall_s,
            "datagrams_per_s": tx_dgrams / report.wall_s, "fleet_step_ms": step_cost * 1e3, "warmup_s": warm_s,
            "cpu_count": os.cpu_count(), "load_avg_1m": os.getloadavg()[0]}


def _time_fleet_step(fleet: FleetApi, period_s: float, reps: int = 50) -> float:
    t0 = time.perf_counter()
    for _ in range(reps):
        fleet.step(period_s)
    return (time.perf_counter() - t0) / reps


def format_link_bench(results: dict[str, dict[str, Any]]) -> str:
    """Human-readable lines for the figures above."""
    lines = []
    if "fuzz" in results:
        f = results["fuzz"]
        lines.append(f"fuzz: {f['sent']} datagrams at {f['frames_per_s']:.0f}/s, {f['received']} read, "
                     f"{f['dropped']} dropped and counted, pings {f['pings_answered']}/{f['pings_sent']}, "
                     f"alive {f['alive']}, handler errors {f['counters']['handler_errors']}")
    if "lockstep" in results:
        r = results["lockstep"]
        lines.append(f"lockstep {r['team']}: {r['steps']} steps ({r['sim_time_s']:.0f} s) in {r['wall_s']:.2f} s = "
                     f"{r['realtime_factor']:.1f}x real time{_runs(r)}, {r['lockstep_timeouts']} timeouts "
                     f"(client in {'its own process' if r['separate_process'] else 'a thread'}); "
                     f"{r['wall_per_step_us']:.0f} us per step, of which the fleet's step "
                     f"{r['fleet_step_us']:.0f} us (alone it allows {r['fleet_bound_realtime_factor']:.0f}x)")
    for key in ("realtime_reference", "realtime"):
        if key in results:
            r = results[key]
            lines.append(f"real time {r['n_vehicles']} vehicles, {r['period_ms']:.0f} ms loop: lateness p50 "
                         f"{r['lateness_p50_ms']:.2f} ms, p99 {r['lateness_p99_ms']:.2f} ms, "
                         f"max {r['lateness_max_ms']:.1f} ms, "
                         f"{r['messages_per_s']:.0f} msgs/s, fleet step {r['fleet_step_ms']:.2f} ms")
    if "mission" in results:
        r = results["mission"]
        lines.append(f"hgam-fly sim --uavs {r['team']} (policy {r['policy']}, lockstep): {r['sim_time_s']:.0f} s of "
                     f"flight in {r['flight_wall_s']:.1f} s = {r['realtime_factor']:.1f}x real time{_runs(r)}; "
                     f"start-up and shutdown {r['startup_s']:.1f} s apart; C {r['C']:.3f}")
    return "\n".join(lines)


def run_mission_bench(team: str = "2m1c", policy: str | None = None, seed: int = 0) -> dict[str, Any]:
    """``hgam-fly sim --uavs TEAM`` (the whole mission, one agent process per UAV, lockstep): vehicle
    time over the wall time of the flight, with start-up and shutdown apart."""
    import tempfile

    from hgam_fly.profile import load_profile
    from hgam_fly.registry import default_policy
    from hgam_fly.sim.team import fly_mission

    profile = load_profile("paper-2m1c", team=team)
    policy = policy or default_policy(profile)
    with tempfile.TemporaryDirectory() as tmp:
        r = fly_mission("paper-2m1c", policy=policy, seed=seed, lockstep=True, tlog_dir=tmp)
    return {"team": team, "policy": policy, "seed": seed, "sim_time_s": r.sim_time_s,
            "flight_wall_s": r.flight_wall_s, "realtime_factor": r.realtime_factor,
            "startup_s": r.wall_s - r.flight_wall_s, "steps": r.steps, "C": r.metrics["C"],
            "load_avg_1m": os.getloadavg()[0]}


def median_run(run: Callable[[], dict[str, Any]], repeats: int,
               host_ms: Callable[[], float] | None = None) -> dict[str, Any]:
    """The run whose ``realtime_factor`` is the median of ``repeats`` runs (of an even number, the upper
    middle one), with every run's factor in ``runs``: a shared host's speed moves within minutes,
    and one run says little. ``host_ms`` (default :func:`~hgam_fly.bench.host.python_reference_ms`)
    is timed right before each run, and kept beside its factor in ``runs_host_ms``: what the
    machine's speed was when that run was taken."""
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}.")
    if host_ms is None:
        from hgam_fly.bench.host import python_reference_ms as host_ms
    results = []
    for _ in range(repeats):
        before = host_ms()
        results.append({**run(), "host_ms": before})
    results.sort(key=lambda r: r["realtime_factor"])
    return {**results[len(results) // 2], "runs": [r["realtime_factor"] for r in results],
            "runs_host_ms": [r["host_ms"] for r in results]}


def run_link_bench(fuzz_frames: int = 100_000, lockstep_steps: int = 3000, realtime_s: float = 10.0,
                   n_vehicles: int = 64, mission: bool = True, reference_vehicles: int = 64,
                   repeats: int = 3) -> dict[str, dict[str, Any]]:
    """The figures of ``hgam-fly bench sim`` (print them with :func:`format_link_bench`): the fuzz, the
    lockstep team, real time with ``n_vehicles`` and, beside it in the same run, with
    ``reference_vehicles`` (the earlier figure's fleet), and the whole mission with agents. The
    lockstep team and the mission are the median of ``repeats`` runs."""
    out = {"fuzz": run_fuzz(fuzz_frames),
           "lockstep": median_run(lambda: run_lockstep_bench(steps=lockstep_steps), repeats)}
    if n_vehicles != reference_vehicles:
        out["realtime_reference"] = run_realtime_jitter_bench(reference_vehicles, duration_s=realtime_s)
    out["realtime"] = run_realtime_jitter_bench(n_vehicles, duration_s=realtime_s)
    if mission:
        out["mission"] = median_run(run_mission_bench, repeats)
    return out


def _runs(r: dict[str, Any]) -> str:
    runs, hosts = r.get("runs", []), r.get("runs_host_ms", [])
    host = (f"; the host loop {min(hosts):.0f}-{max(hosts):.0f} ms before them, {r['host_ms']:.0f} before "
            "this one" if hosts else "")
    return f" (median of {len(runs)} runs, {min(runs):.0f}-{max(runs):.0f}x{host})" if len(runs) > 1 else ""


if __name__ == "__main__":
    import sys

    print(format_link_bench(run_link_bench(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)))
