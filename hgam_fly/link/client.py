"""A small typed MAVLink client over UDP, for tests, benchmarks and scripts.

    with VehicleLink(listen_port=14540) as link:         # where vehicle 0 sends
        link.wait_heartbeat(timeout_s=5)
        link.arm()                                       # waits for COMMAND_ACK, raises on refusal
        link.set_velocity_ned(1.0, 0.0, 0.0)
        pos = link.wait_message("LOCAL_POSITION_NED", timeout_s=1)

pymavlink's own waits (``recv_match`` returning None, ``motors_armed_wait`` never returning)
are not used: every wait here has a timeout and raises :class:`LinkTimeoutError` when it runs
out, and every command waits for its COMMAND_ACK (retried like MAVSDK: 3 tries, 0.5 s apart)
and raises :class:`LinkError` carrying the MAV_RESULT when it is refused.

The link binds ``listen_host:listen_port`` (the vehicle sends first) and answers to the address
the vehicle's frames come from. It keeps the latest message of each type in ``latest``.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hgam_fly.errors import LinkError, LinkTimeoutError
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.framing import FrameDecoder, FramePacker, datagram_frames
from hgam_fly.link.px4 import PX4_AUTO_SUB, PX4_MAIN, decode_custom_mode
from hgam_fly.link.signing import setup_signing

MAV_RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                    5: "IN_PROGRESS", 6: "CANCELLED"}
# SET_POSITION_TARGET_LOCAL_NED type masks: MAVSDK's velocity-only and position-only setpoints
TYPE_MASK_VELOCITY = 0x9C7 | 0x400  # ignore position, acceleration, yaw rate (and yaw unless given)
TYPE_MASK_POSITION = 0x9F8 | 0x400
FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8
LOCKSTEP_GOODBYE = 0xFFFFFFFF   # HGAM_LOCKSTEP.step from a client that leaves


def _msg_id(frame: bytes) -> int:
    if frame[0] == 0xFD and len(frame) >= 10:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)
    return frame[5] if len(frame) >= 6 else -1


class VehicleLink:
    """A ground-station end of one vehicle's UDP link (see the module docstring)."""

    def __init__(self, listen_port: int, listen_host: str = "127.0.0.1", *, target_system: int | None = None,
                 signing_key: bytes | None = None, source_system: int = 255, source_component: int = 190,
                 link_id: int = 1) -> None:
        self._m = load_dialect()
        self.mav = self._m.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        if signing_key is not None:
            setup_signing(self.mav, signing_key, allow_unsigned=(), link_id=link_id)
        self._packer = FramePacker(self.mav)
        self._decoder = FrameDecoder(self.mav)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((listen_host, listen_port))
        self.sock.setblocking(False)      # waits go through select, so reads never block
        self.target_system = target_system
        self.vehicle_addr: tuple | None = None
        self.latest: dict[str, Any] = {}
        self.received = 0
        self._handlers: list[Callable[[Any], None]] = []
        # messages read but not yet returned by a wait (e.g. what came in the same datagram burst as an ack)
        self._pending: deque[Any] = deque(maxlen=4096)
        # message ids to decode; None: all. A client that needs a few messages skips the rest
        # by the id in the frame header (and so does not check their CRC or signature either).
        self.decode_only: set[int] | None = None
        self.skipped = 0

    # ---------------------------------------------------------------- plumbing

    @property
    def dialect(self) -> Any:
        """The generated hgam dialect module (message classes, MAV_* constants)."""
        return self._m

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def on_message(self, handler: Callable[[Any], None]) -> None:
        """Call ``handler(msg)`` for every message received from now on."""
        self._handlers.append(handler)

    def pump(self, timeout_s: float = 0.0, max_datagrams: int = 10_000) -> list[Any]:
        """Read what has arrived (waiting up to ``timeout_s`` for the first datagram)."""
        out: list[Any] = []
        if timeout_s > 0 and not select.select([self.sock], [], [], timeout_s)[0]:
            return out
        fast_decode = self._decoder.decode
        wanted = self.decode_only
        for chunk, addr in self._frames(max_datagrams):
            if wanted is not None and _msg_id(chunk) not in wanted:
                self.skipped += 1
                continue
            try:
                msg = fast_decode(chunk)
                if msg is None:
                    msg = self.mav.decode(bytearray(chunk))
            except Exception:  # a frame we cannot check or read: a client ignores it
                continue
            mtype = msg.get_type()
            if mtype.startswith("UNKNOWN") or not self._from_vehicle(msg.get_srcSystem(), addr):
                continue
            self.latest[mtype] = msg
            out.append(msg)
            self._pending.append(msg)
            for h in self._handlers:
                h(msg)
        return out

    def pump_fields(self, msg_id: int, max_datagrams: int = 10_000) -> list[tuple]:
        """The field values of every message ``msg_id`` from the vehicle in what has arrived, each
        in the order of its class's ``fieldnames``; other frames are skipped (counted in
        ``skipped``). Unsigned frames are read without building message objects (the hot path of
        a client that needs one message, such as a lockstep client); on a signed link every
        frame takes :meth:`pump`, which checks its signature."""
        if self.mav.signing.secret_key is not None:
            names = self._m.mavlink_map[msg_id].fieldnames
            return [tuple(getattr(msg, n) for n in names) for msg in self.pump(0.0, max_datagrams)
                    if msg.get_msgId() == msg_id]
        out: list[tuple] = []
        fields = self._decoder.fields
        for chunk, addr in self._frames(max_datagrams):
            if _msg_id(chunk) != msg_id:
                self.skipped += 1
                continue
            values = fields(chunk)
            # a damaged frame (CRC, length) is dropped, as pump drops it
            if values is not None and self._from_vehicle(chunk[5], addr):
                out.append(values)
        return out

    def _frames(self, max_datagrams: int) -> Iterator[tuple[bytes, tuple]]:
        """Each frame of the datagrams that have arrived (at most ``max_datagrams``), with its sender."""
        recvfrom = self.sock.recvfrom
        for _ in range(max_datagrams):
            try:
                data, addr = recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            for kind, chunk in datagram_frames(data):
                if kind == "frame":
                    yield chunk, addr

    def _from_vehicle(self, src_system: int, addr: tuple) -> bool:
        """Whether a message from ``src_system`` is the vehicle's (the first sender's, without a
        ``target_system``); counts it and keeps its address if so."""
        if self.target_system is None:
            self.target_system = src_system
        if src_system != self.target_system:
            return False
        self.vehicle_addr = addr
        self.received += 1
        return True

    def send(self, msg: Any) -> None:
        if self.vehicle_addr is None:
            raise LinkError("no frame has come from the vehicle yet, so its address is unknown; "
                            "call wait_heartbeat() first.")
        self.sock.sendto(msg.pack(self.mav), self.vehicle_addr)
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def send_frame(self, name: str, *args: Any) -> None:
        """Pack and send one message without building a pymavlink object (the fast path)."""
        if self.vehicle_addr is None:
            raise LinkError("no frame has come from the vehicle yet; call wait_heartbeat() first.")
        self.sock.sendto(self._packer.pack(name, *args), self.vehicle_addr)

    def send_bytes(self, data: bytes) -> None:
        if self.vehicle_addr is None:
            raise LinkError("no frame has come from the vehicle yet; call wait_heartbeat() first.")
        self.sock.sendto(data, self.vehicle_addr)

    def wait_message(self, types: str | Iterable[str], timeout_s: float,
                     condition: Callable[[Any], bool] | None = None, include_pending: bool = False) -> Any:
        """The next message of one of ``types`` (meeting ``condition``) within ``timeout_s``.

        ``include_pending``: also look at messages read before this call and not returned yet
        (an answer that came right behind an acknowledgement); otherwise they are discarded.
        """
        wanted = {types} if isinstance(types, str) else set(types)
        if not include_pending:
            self._pending.clear()
        deadline = time.monotonic() + timeout_s
        while True:
            while self._pending:
                msg = self._pending.popleft()
                if msg.get_type() in wanted and (condition is None or condition(msg)):
                    return msg
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise LinkTimeoutError(
                    f"no {' or '.join(sorted(wanted))} from system {self.target_system} within {timeout_s} s.")
            self.pump(min(remaining, 0.05))

    def wait_heartbeat(self, timeout_s: float = 5.0) -> Any:
        return self.wait_message("HEARTBEAT", timeout_s)

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Pump messages until ``predicate()`` holds; raise after ``timeout_s`` naming ``what``."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() >= deadline:
                raise LinkTimeoutError(f"system {self.target_system}: {what} did not happen within {timeout_s} s.")
            self.pump(0.02)

    # ---------------------------------------------------------------- state

    @property
    def armed(self) -> bool:
        hb = self.latest.get("HEARTBEAT")
        return bool(hb and hb.base_mode & self._m.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> tuple[int, int]:
        hb = self.latest.get("HEARTBEAT")
        return decode_custom_mode(hb.custom_mode) if hb else (0, 0)

    # ---------------------------------------------------------------- commands

    def command_long(self, command: int, params: Iterable[float] = (), *, timeout_s: float = 0.5,
                     retries: int = 3, check: bool = True) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; returns the MAV_RESULT.

        ``check``: raise :class:`LinkError` unless the result is ACCEPTED.
        """
        p = [*list(params), *[0.0] * 7][:7]
        for attempt in range(retries):
            self.send(self.mav.command_long_encode(self.target_system, 1, command, attempt, *p))
            try:
                ack = self.wait_message("COMMAND_ACK", timeout_s, lambda a: a.command == command)
            except LinkTimeoutError:
                continue
            if check and ack.result != self._m.MAV_RESULT_ACCEPTED:
                raise LinkError(f"system {self.target_system} refused command {command} with "
                                f"MAV_RESULT_{MAV_RESULT_NAMES.get(ack.result, ack.result)}.")
            return int(ack.result)
        raise LinkTimeoutError(f"system {self.target_system} did not acknowledge command {command} "
                               f"in {retries} tries of {timeout_s} s.")

    def arm(self, **kw: Any) -> int:
        return self.command_long(self._m.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], **kw)

    def disarm(self, force: bool = False, **kw: Any) -> int:
        return self.command_long(self._m.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0 if force else 0.0], **kw)

    def takeoff(self, **kw: Any) -> int:
        nan = math.nan
        return self.command_long(self._m.MAV_CMD_NAV_TAKEOFF, [-1.0, 0.0, 0.0, nan, nan, nan, nan], **kw)

    def land(self, **kw: Any) -> int:
        return self.command_long(self._m.MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan],
                                 **kw)

    def set_mode(self, main: int, sub: int = 0, **kw: Any) -> int:
        base = float(self._m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        return self.command_long(self._m.MAV_CMD_DO_SET_MODE, [base, float(main), float(sub)], **kw)

    def set_offboard(self, **kw: Any) -> int:
        return self.set_mode(PX4_MAIN["OFFBOARD"], 0, **kw)

    def set_hold(self, **kw: Any) -> int:
        return self.set_mode(PX4_MAIN["AUTO"], PX4_AUTO_SUB["LOITER"], **kw)

    def set_message_interval(self, name: str, hz: float, **kw: Any) -> int:
        msg_id = getattr(self._m, f"MAVLINK_MSG_ID_{name}")
        interval = -1.0 if hz <= 0 else 1e6 / hz
        return self.command_long(self._m.MAV_CMD_SET_MESSAGE_INTERVAL, [float(msg_id), interval], **kw)

    def request_message(self, name: str, timeout_s: float = 1.0) -> Any:
        msg_id = getattr(self._m, f"MAVLINK_MSG_ID_{name}")
        self.command_long(self._m.MAV_CMD_REQUEST_MESSAGE, [float(msg_id)])
        return self.wait_message(name, timeout_s, include_pending=True)

    # ---------------------------------------------------------------- parameters

    def get_param(self, name: str, timeout_s: float = 1.0) -> float:
        self.send(self.mav.param_request_read_encode(self.target_system, 1, name.encode(), -1))
        return float(self.wait_message("PARAM_VALUE", timeout_s, lambda p: p.param_id == name).param_value)

    def set_param(self, name: str, value: float, timeout_s: float = 1.0) -> float:
        """Set a REAL32 parameter; returns the value the vehicle reports back (unchanged if refused)."""
        self.send(self.mav.param_set_encode(self.target_system, 1, name.encode(), float(value),
                                            self._m.MAV_PARAM_TYPE_REAL32))
        return float(self.wait_message("PARAM_VALUE", timeout_s, lambda p: p.param_id == name).param_value)

    # ---------------------------------------------------------------- setpoints and lockstep

    def set_velocity_ned(self, north_m_s: float, east_m_s: float, down_m_s: float, yaw_deg: float | None = None,
                         frame: int = FRAME_LOCAL_NED) -> None:
        mask = TYPE_MASK_VELOCITY if yaw_deg is None else TYPE_MASK_VELOCITY & ~0x400
        yaw = math.radians(yaw_deg) if yaw_deg is not None else 0.0
        self.send_frame("SET_POSITION_TARGET_LOCAL_NED", 0, self.target_system, 1, frame, mask, 0.0, 0.0, 0.0,
                        north_m_s, east_m_s, down_m_s, 0.0, 0.0, 0.0, yaw, 0.0)

    def set_position_ned(self, north_m: float, east_m: float, down_m: float, yaw_deg: float | None = None) -> None:
        mask = TYPE_MASK_POSITION if yaw_deg is None else TYPE_MASK_POSITION & ~0x400
        yaw = math.radians(yaw_deg) if yaw_deg is not None else 0.0
        self.send(self.mav.set_position_target_local_ned_encode(
            0, self.target_system, 1, FRAME_LOCAL_NED, mask, north_m, east_m, down_m, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, yaw, 0.0))

    def lockstep_done(self, step: int, hold_until_step: int = 0) -> None:
        """Tell the vehicle this client is done with lockstep step ``step``; with
        ``hold_until_step`` (> step), that its setpoints stand unchanged through that step and it
        sends nothing before then (see :mod:`hgam_fly.sim.clock`)."""
        self.send_frame("HGAM_LOCKSTEP", 0, step & 0xFFFFFFFF, 0, self.target_system, hold_until_step & 0xFFFFFFFF)

    def lockstep_goodbye(self) -> None:
        """Tell the vehicle this client leaves: its lockstep clock stops waiting for it at once."""
        self.send_frame("HGAM_LOCKSTEP", 0, LOCKSTEP_GOODBYE, 0, self.target_system)
