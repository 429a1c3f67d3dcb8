"""An in-memory fleet for the endpoint tests: PX4-like modes over first-order point-mass motion.

:class:`FakeFleet` implements :class:`hgam_fly.sim.fleet_api.FleetApi` with just enough of PX4's
behaviour for a MAVLink client to fly it: arming on the ground, AUTO TAKEOFF to MIS_TAKEOFF_ALT
then Hold, AUTO LAND / RTL, OFFBOARD only while setpoints stream (lost for longer than
COM_OF_LOSS_T: Hold), velocity tracking with a time constant and an acceleration limit. It is a
stand-in while the real ``hgam_fly.sim.fleet.Fleet`` is written, and keeps the endpoint tests
independent of the dynamics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hgam_fly.link.px4 import MAV_PARAM_TYPE_REAL32, PX4_AUTO_SUB, PX4_MAIN
from hgam_fly.sim.fleet_api import VehicleSnapshot

CMD_ARM = 400
CMD_TAKEOFF = 22
CMD_LAND = 21
CMD_RTL = 20
CMD_SET_MODE = 176
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
FORCE_DISARM = 21196

OFFBOARD = PX4_MAIN["OFFBOARD"]
AUTO = PX4_MAIN["AUTO"]
LOITER, TAKEOFF, LAND, RTL = PX4_AUTO_SUB["LOITER"], PX4_AUTO_SUB["TAKEOFF"], PX4_AUTO_SUB["LAND"], PX4_AUTO_SUB["RTL"]

DEFAULT_PARAMS = {
    "MIS_TAKEOFF_ALT": 2.5,
    "COM_OF_LOSS_T": 1.0,
    "MPC_XY_VEL_MAX": 12.0,
    "MPC_Z_VEL_MAX_UP": 3.0,
    "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_ACC_HOR": 3.0,
    "MPC_TKO_SPEED": 1.5,
    "MPC_LAND_SPEED": 0.7,
}
PARAM_RANGES = {"COM_OF_LOSS_T": (0.0, 60.0), "MIS_TAKEOFF_ALT": (0.5, 100.0)}
DEFAULT_RANGE = (0.01, 100.0)   # every other parameter is a positive speed or acceleration
VEL_TAU_S = 0.25
BATTERY_DRAIN_PER_S = 0.002


class FakeFleet:
    """V point-mass vehicles with a PX4-like mode machine (see the module docstring)."""

    def __init__(self, n_vehicles: int, spacing_m: float = 2.0) -> None:
        self.n_vehicles = n_vehicles
        self.time_s = 0.0
        self.origin_alt_amsl_m = 0.0
        self.pos = np.zeros((n_vehicles, 3))
        self.pos[:, 1] = np.arange(n_vehicles) * spacing_m
        self.home = self.pos.copy()
        self.vel = np.zeros((n_vehicles, 3))
        self.yaw = np.zeros(n_vehicles)
        self.armed = np.zeros(n_vehicles, bool)
        self.main = np.full(n_vehicles, AUTO)
        self.sub = np.full(n_vehicles, LOITER)
        self.hold = self.pos.copy()
        self.battery = np.ones(n_vehicles)
        self.failsafe = [""] * n_vehicles
        self.sp_time = np.full(n_vehicles, -math.inf)
        self.sp_vel = np.zeros((n_vehicles, 3))
        self.sp_pos = np.full((n_vehicles, 3), np.nan)
        self.params = [dict(DEFAULT_PARAMS) for _ in range(n_vehicles)]
        self.commands: list[tuple[int, int, tuple]] = []
        self.steps = 0

    # ---------------------------------------------------------------- FleetApi

    def param_names(self) -> list[str]:
        return list(DEFAULT_PARAMS)

    def param_type(self, name: str) -> int:
        return MAV_PARAM_TYPE_REAL32

    def get_param(self, i: int, name: str) -> float | None:
        return self.params[i].get(name)

    def set_param(self, i: int, name: str, value: float) -> bool:
        if name not in self.params[i] or not math.isfinite(value):
            return False
        lo, hi = PARAM_RANGES.get(name, DEFAULT_RANGE)
        if not lo <= value <= hi:
            return False
        self.params[i][name] = float(value)
        return True

    def _landed(self, i: int) -> bool:
        return self.pos[i, 2] >= self.home[i, 2] - 0.05

    def command_long(self, i: int, command: int, params: tuple[float, ...]) -> int:
        self.commands.append((i, command, params))
        p = params
        if command == CMD_ARM:
            if p[0] == 1.0:
                if self.armed[i]:
                    return ACCEPTED
                if not self._landed(i) or self.battery[i] < 0.1:
                    return DENIED
                self.armed[i] = True
                self.hold[i] = self.pos[i]
                return ACCEPTED
            if p[0] == 0.0:
                if not self._landed(i) and p[1] != FORCE_DISARM:
                    return DENIED
                self.armed[i] = False
                return ACCEPTED
            return DENIED
        if command == CMD_TAKEOFF:
            if not self.armed[i]:
                return DENIED
            self.main[i], self.sub[i] = AUTO, TAKEOFF
            return ACCEPTED
        if command in (CMD_LAND, CMD_RTL):
            if not self.armed[i]:
                return DENIED
            self.main[i], self.sub[i] = AUTO, (LAND if command == CMD_LAND else RTL)
            return ACCEPTED
        if command == CMD_SET_MODE:
            if not all(math.isfinite(x) for x in p[:3]) or not int(p[0]) & 1:
                return DENIED
            main, sub = int(p[1]), int(p[2])
            if main == OFFBOARD:
                if self.time_s - self.sp_time[i] > self.params[i]["COM_OF_LOSS_T"]:
                    return DENIED  # PX4: offboard needs setpoints streaming first
                self.main[i], self.sub[i] = OFFBOARD, 0
                self.failsafe[i] = ""
                return ACCEPTED
            if main == AUTO and sub in (LOITER, LAND, RTL, TAKEOFF):
                if sub == LOITER:
                    self.hold[i] = self.pos[i]
                self.main[i], self.sub[i] = AUTO, sub
                return ACCEPTED
            return DENIED
        return UNSUPPORTED

    def set_position_target_local_ned(self, i: int, frame: int, type_mask: int, pos: np.ndarray, vel: np.ndarray,
                                      acc: np.ndarray, yaw: float, yaw_rate: float) -> bool:
        if frame not in (1, 8):
            return False
        use_pos = not type_mask & 0b111
        use_vel = not type_mask & 0b111000
        used = ([pos] if use_pos else []) + ([vel] if use_vel else [])
        if not used or any(not np.all(np.isfinite(a)) for a in used):
            return False
        if (use_vel and np.max(np.abs(vel)) > 20.0) or (use_pos and np.max(np.abs(pos)) > 1e4):
            return False
        v = np.asarray(vel, float)
        if frame == 8 and use_vel:
            c, s = math.cos(self.yaw[i]), math.sin(self.yaw[i])
            v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        self.sp_vel[i] = v if use_vel else 0.0
        self.sp_pos[i] = pos if use_pos else np.nan
        self.sp_time[i] = self.time_s
        return True

    def step(self, dt_s: float) -> None:
        self.steps += 1
        self.time_s += dt_s
        for i in range(self.n_vehicles):
            self._step_one(i, dt_s)

    def _step_one(self, i: int, dt: float) -> None:
        prm = self.params[i]
        target = np.zeros(3)
        if self.armed[i]:
            self.battery[i] = max(self.battery[i] - BATTERY_DRAIN_PER_S * dt, 0.0)
            if self.main[i] == OFFBOARD:
                if self.time_s - self.sp_time[i] > prm["COM_OF_LOSS_T"]:
                    self.main[i], self.sub[i] = AUTO, LOITER
                    self.hold[i] = self.pos[i]
                    self.failsafe[i] = "offboard_loss"
                elif np.all(np.isfinite(self.sp_pos[i])):
                    target = 1.0 * (self.sp_pos[i] - self.pos[i]) + self.sp_vel[i]
                else:
                    target = self.sp_vel[i].copy()
            if self.main[i] == AUTO:
                if self.sub[i] == TAKEOFF:
                    alt = self.home[i, 2] - prm["MIS_TAKEOFF_ALT"]
                    target[2] = -prm["MPC_TKO_SPEED"] if self.pos[i, 2] > alt + 0.05 else 0.0
                    target[:2] = 1.0 * (self.hold[i, :2] - self.pos[i, :2])
                    if self.pos[i, 2] <= alt + 0.05:
                        self.sub[i] = LOITER
                        self.hold[i] = self.pos[i].copy()
                        self.hold[i, 2] = alt
                elif self.sub[i] == LOITER:
                    target = 1.0 * (self.hold[i] - self.pos[i])
                elif self.sub[i] == LAND or self.sub[i] == RTL:
                    if self.sub[i] == RTL and np.linalg.norm(self.home[i, :2] - self.pos[i, :2]) > 0.2:
                        target[:2] = 1.0 * (self.home[i, :2] - self.pos[i, :2])
                    else:
                        target[2] = prm["MPC_LAND_SPEED"]
        target[:2] = _clip_norm(target[:2], prm["MPC_XY_VEL_MAX"])
        target[2] = min(max(target[2], -prm["MPC_Z_VEL_MAX_UP"]), prm["MPC_Z_VEL_MAX_DN"])
        dv = (target - self.vel[i]) * min(dt / VEL_TAU_S, 1.0)
        dv[:2] = _clip_norm(dv[:2], prm["MPC_ACC_HOR"] * 2.0 * dt)
        self.vel[i] += dv
        if not self.armed[i]:
            self.vel[i] = 0.0
        self.pos[i] += self.vel[i] * dt
        if self.pos[i, 2] > self.home[i, 2]:
            self.pos[i, 2] = self.home[i, 2]
            self.vel[i, 2] = min(self.vel[i, 2], 0.0)
            if self.armed[i] and self.main[i] == AUTO and self.sub[i] in (LAND, RTL):
                self.armed[i] = False
                self.sub[i] = LOITER

    def snapshot(self, i: int) -> VehicleSnapshot:
        landed = self._landed(i)
        if self.main[i] == AUTO and self.sub[i] == TAKEOFF:
            landed_state = 3
        elif self.main[i] == AUTO and self.sub[i] == LAND and not landed:
            landed_state = 4
        else:
            landed_state = 1 if landed else 2
        return VehicleSnapshot(
            time_s=self.time_s, pos_ned_m=self.pos[i].copy(), vel_ned_m_s=self.vel[i].copy(),
            att_rpy_rad=np.array([0.0, 0.0, self.yaw[i]]), rates_rad_s=np.zeros(3), armed=bool(self.armed[i]),
            main_mode=int(self.main[i]), sub_mode=int(self.sub[i]), landed_state=landed_state,
            battery_remaining=float(self.battery[i]), battery_voltage_v=12.6 * (0.85 + 0.15 * self.battery[i]),
            battery_current_a=10.0 if self.armed[i] else 0.5, home_ned_m=self.home[i].copy(),
            failsafe=self.failsafe[i], healthy=True, armable=bool(self.battery[i] >= 0.1))


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


def free_base_port(n: int, spread: int = 2000, tries: int = 50, seed: int | None = None) -> int:
    """A base port B such that UDP ports B..B+n-1 and B+spread..B+spread+n-1 are free on 127.0.0.1
    (the simulator's client ports and its own ports, with ``bind_base_port = B + spread``)."""
    import random
    import socket

    rng = random.Random(seed)
    for _ in range(tries):
        base = rng.randrange(20000, 60000 - spread - n)
        socks = []
        try:
            for p in [*range(base, base + n), *range(base + spread, base + spread + n)]:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no block of {n} free UDP ports found in {tries} tries")



class Rig:
    """A 2-vehicle simulator on the lockstep clock, ticked by hand, and a client of vehicle 0."""

    def __init__(self, config: Any = None, signing_key: bytes | None = None, **sim_kw: Any) -> None:
        from hgam_fly.link.client import VehicleLink
        from hgam_fly.sim.runner import SimConfig, Simulator

        base = free_base_port(2)
        self.fleet = FakeFleet(2)
        cfg = config or SimConfig(realtime=False)
        cfg.base_port, cfg.bind_base_port = base, base + 2000
        self.sim = Simulator(self.fleet, cfg, **sim_kw)
        self.ep = self.sim.endpoints[0]
        self.link = VehicleLink(base, signing_key=signing_key)
        self.sim.start()
        self.link.wait_heartbeat(1.0)

    def exchange(self, wait_s: float = 0.05) -> list:
        """Let the vehicle read and answer what the client sent; return what the client got."""
        self.sim.service(wait_s)
        return self.link.pump(wait_s)

    def command(self, command: int, *params: float) -> tuple[int | None, list]:
        """COMMAND_LONG to vehicle 0: (ack result or None, everything that came back)."""
        p = [*params, *[0.0] * 7][:7]
        self.link.send(self.link.mav.command_long_encode(1, 1, command, 0, *p))
        got = self.exchange()
        acks = [g.result for g in got if g.get_type() == "COMMAND_ACK" and g.command == command]
        return (acks[0] if acks else None), got

    def request(self, name: str):
        m = self.link._m
        result, got = self.command(m.MAV_CMD_REQUEST_MESSAGE, getattr(m, f"MAVLINK_MSG_ID_{name}"))
        assert result == m.MAV_RESULT_ACCEPTED
        return next(g for g in got if g.get_type() == name)

    def param(self, name: str, value: float | None = None) -> float | None:
        """Read (or set, then read back) a parameter of vehicle 0; None if no PARAM_VALUE came."""
        if value is None:
            self.link.send(self.link.mav.param_request_read_encode(1, 1, name.encode(), -1))
        else:
            self.link.send(self.link.mav.param_set_encode(1, 1, name.encode(), value, 9))
        got = [g for g in self.exchange() if g.get_type() == "PARAM_VALUE" and g.param_id == name]
        return got[-1].param_value if got else None

    def ticks(self, n: int) -> list:
        got = []
        for _ in range(n):
            self.sim.tick()
            got += self.link.pump(0.0)
        return got + self.link.pump(0.02)

    def close(self) -> None:
        self.link.close()
        self.sim.close()


