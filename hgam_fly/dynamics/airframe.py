"""Airframe files (``sim/airframes/<name>.yaml``) and sim world files (``sim/worlds/<name>.yaml``).

An airframe file describes one multirotor: its body (mass, inertia, rotors, drag, motor lag), the
simulation rates, its battery, a few emulation constants, and the autopilot's parameters under
their PX4 names (``autopilot.MPC_XY_VEL_MAX``, ...). :func:`load_airframe` reads one into a frozen
:class:`Airframe`, refusing unknown keys, wrong types and out-of-range values with an
:class:`~hgam_fly.errors.AirframeError` whose message names the file, the field and what was
expected. Every number the dynamics and the emulated autopilot use comes from here.

A sim world file (:class:`WorldScale`, :func:`load_world_scale`) says how mission units and
steps map to metres and seconds, and where the local NED origin is on Earth. Mission x points
east, y north, altitude up; NED is north, east, down in metres:

    north_m = y * unit_m,  east_m = x * unit_m,  down_m = -altitude * unit_m

so the workspace corner (0, 0) on the ground is the NED origin.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hgam_fly.config_files import describe_validation_error, lists_to_tuples, read_yaml_mapping
from hgam_fly.errors import AirframeError
from hgam_fly.resources import resource_dir

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Frac = Annotated[float, Field(ge=0, le=1)]

# Integer-valued PX4 parameters (MAV_PARAM_TYPE_INT32 on the wire); the rest are REAL32.
INT_PARAMS = frozenset({"COM_LOW_BAT_ACT", "GF_ACTION", "MPC_USE_HTE"})


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class BodySpec(_Strict):
    mass_kg: Pos
    inertia_kg_m2: tuple[Pos, Pos, Pos]
    rotors: Annotated[int, Field(ge=3, le=12)]
    rotor_thrust_max_n: Pos
    rotor_torque_max_nm: Pos
    arm_length_m: Pos
    linear_drag_n_per_m_s: NonNeg
    motor_time_constant_s: Pos


class SimulationSpec(_Strict):
    physics_hz: Annotated[int, Field(ge=10, le=10_000)]
    autopilot_hz: Annotated[int, Field(ge=1, le=1000)]
    gravity_m_s2: Pos

    @model_validator(mode="after")
    def _divides(self) -> SimulationSpec:
        if self.physics_hz % self.autopilot_hz:
            raise ValueError(
                f"autopilot_hz {self.autopilot_hz} must divide physics_hz {self.physics_hz} so the autopilot "
                "logic runs on physics steps"
            )
        return self


class BatterySpec(_Strict):
    cells: Annotated[int, Field(ge=1, le=24)]
    capacity_ah: Pos
    v_charged_cell_v: Pos
    v_empty_cell_v: Pos
    internal_resistance_ohm: NonNeg
    hover_current_a: Pos
    avionics_current_a: NonNeg
    initial_fraction: Frac

    @model_validator(mode="after")
    def _voltages(self) -> BatterySpec:
        if self.v_empty_cell_v >= self.v_charged_cell_v:
            raise ValueError(
                f"v_empty_cell_v {self.v_empty_cell_v} must be below v_charged_cell_v {self.v_charged_cell_v}"
            )
        return self


class EmulationSpec(_Strict):
    takeoff_climb_m: Pos
    takeoff_climb_rate_m_s: Pos
    geofence_margin_m: NonNeg
    max_position_m: Pos


class AutopilotSpec(_Strict):
    """The autopilot's parameters under their PX4 names (per vehicle at run time)."""

    MPC_XY_P: NonNeg
    MPC_Z_P: NonNeg
    MPC_XY_VEL_P_ACC: NonNeg
    MPC_XY_VEL_I_ACC: NonNeg
    MPC_XY_VEL_D_ACC: NonNeg
    MPC_Z_VEL_P_ACC: NonNeg
    MPC_Z_VEL_I_ACC: NonNeg
    MPC_Z_VEL_D_ACC: NonNeg
    MPC_XY_VEL_MAX: Pos
    MPC_XY_CRUISE: Pos
    MPC_Z_VEL_MAX_UP: Pos
    MPC_Z_VEL_MAX_DN: Pos
    MPC_ACC_HOR: Pos
    MPC_ACC_UP_MAX: Pos
    MPC_ACC_DOWN_MAX: Pos
    MPC_TILTMAX_AIR: Annotated[float, Field(gt=0, lt=90)]
    MPC_THR_HOVER: Annotated[float, Field(gt=0, lt=1)]
    MPC_USE_HTE: Literal[0, 1]
    MPC_THR_MIN: Frac
    MPC_THR_MAX: Annotated[float, Field(gt=0, le=1)]
    MPC_THR_XY_MARG: Frac
    MPC_TKO_SPEED: Pos
    MPC_LAND_SPEED: Pos
    MPC_LAND_ALT1: NonNeg
    MPC_LAND_ALT2: NonNeg
    MC_ROLL_P: Pos
    MC_PITCH_P: Pos
    MC_YAW_P: Pos
    MC_ROLLRATE_MAX: Pos
    MC_PITCHRATE_MAX: Pos
    MC_YAWRATE_MAX: Pos
    MIS_TAKEOFF_ALT: Pos
    NAV_ACC_RAD: Pos
    NAV_MC_ALT_RAD: Pos
    RTL_RETURN_ALT: NonNeg
    COM_OF_LOSS_T: Pos
    COM_DISARM_LAND: NonNeg
    LNDMC_TRIG_TIME: NonNeg
    BAT_LOW_THR: Frac
    BAT_CRIT_THR: Frac
    BAT_EMERGEN_THR: Frac
    COM_LOW_BAT_ACT: Literal[0, 2, 3]
    GF_ACTION: Literal[0, 1, 2, 3, 5]
    SIM_DRAG_FF: Frac

    @model_validator(mode="after")
    def _orders(self) -> AutopilotSpec:
        problems = check_autopilot_orders(self.model_dump())
        if problems:
            raise ValueError("; ".join(problems))
        return self


def check_autopilot_orders(values: dict[str, float]) -> list[str]:
    """The cross-parameter rules (thresholds in order); empty when the set is consistent."""
    v = values
    out = []
    if not v["MPC_THR_MIN"] < v["MPC_THR_HOVER"] < v["MPC_THR_MAX"]:
        out.append(f"need MPC_THR_MIN < MPC_THR_HOVER < MPC_THR_MAX, got {v['MPC_THR_MIN']}, "
                   f"{v['MPC_THR_HOVER']}, {v['MPC_THR_MAX']}")
    if not v["BAT_EMERGEN_THR"] <= v["BAT_CRIT_THR"] <= v["BAT_LOW_THR"]:
        out.append(f"need BAT_EMERGEN_THR <= BAT_CRIT_THR <= BAT_LOW_THR, got {v['BAT_EMERGEN_THR']}, "
                   f"{v['BAT_CRIT_THR']}, {v['BAT_LOW_THR']}")
    if v["MPC_LAND_ALT2"] > v["MPC_LAND_ALT1"]:
        out.append(f"need MPC_LAND_ALT2 <= MPC_LAND_ALT1, got {v['MPC_LAND_ALT2']} > {v['MPC_LAND_ALT1']}")
    if v["MPC_XY_CRUISE"] > v["MPC_XY_VEL_MAX"]:
        out.append(f"need MPC_XY_CRUISE <= MPC_XY_VEL_MAX, got {v['MPC_XY_CRUISE']} > {v['MPC_XY_VEL_MAX']}")
    return out


class Airframe(_Strict):
    """One multirotor: body, simulation rates, battery, emulation constants, autopilot parameters."""

    name: str
    description: str
    body: BodySpec
    simulation: SimulationSpec
    battery: BatterySpec
    emulation: EmulationSpec
    autopilot: AutopilotSpec

    @model_validator(mode="after")
    def _can_hover(self) -> Airframe:
        weight = self.body.mass_kg * self.simulation.gravity_m_s2
        thrust = self.body.rotors * self.body.rotor_thrust_max_n * self.autopilot.MPC_THR_MAX
        if thrust <= weight:
            raise ValueError(
                f"the rotors give at most {thrust:.2f} N (body.rotors x body.rotor_thrust_max_n x "
                f"autopilot.MPC_THR_MAX), not more than the weight {weight:.2f} N: the vehicle cannot fly"
            )
        return self

    @property
    def weight_n(self) -> float:
        return self.body.mass_kg * self.simulation.gravity_m_s2

    @property
    def thrust_max_n(self) -> float:
        """All rotors at full thrust, N."""
        return self.body.rotors * self.body.rotor_thrust_max_n


class GeoOrigin(_Strict):
    lat_deg: Annotated[float, Field(ge=-90, le=90)]
    lon_deg: Annotated[float, Field(ge=-180, le=180)]
    alt_amsl_m: float


class WorldScale(_Strict):
    """Mission units and steps in metres and seconds, and where the NED origin lies."""

    name: str
    description: str
    unit_m: Pos
    step_s: Pos
    origin: GeoOrigin

    def speed_m_s(self, units_per_step: float) -> float:
        """A mission speed (units per step) in m/s: 0.13 units/step is 5.2 m/s at 20 m, 0.5 s."""
        return units_per_step * self.unit_m / self.step_s

    def to_ned_m(self, xy: np.ndarray, altitude: np.ndarray | float) -> np.ndarray:
        """Mission positions xy (..., 2) and altitudes (...) in units to NED (..., 3) in metres."""
        xy = np.asarray(xy, dtype=np.float64)
        alt = np.broadcast_to(np.asarray(altitude, dtype=np.float64), xy.shape[:-1])
        return np.stack([xy[..., 1] * self.unit_m, xy[..., 0] * self.unit_m, -alt * self.unit_m], axis=-1)

    def from_ned_m(self, ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """NED positions (..., 3) in metres to mission xy (..., 2) and altitude (...) in units."""
        ned_m = np.asarray(ned_m, dtype=np.float64)
        xy = np.stack([ned_m[..., 1], ned_m[..., 0]], axis=-1) / self.unit_m
        return xy, -ned_m[..., 2] / self.unit_m

    def walls_ned_m(self, size: tuple[float, float, float]) -> np.ndarray:
        """The workspace ``(width, height, ceiling)`` in units as a NED geofence box (6,):
        north_min, north_max, east_min, east_max, down_min (the ceiling), down_max (the ground)."""
        w, h, c = size
        return np.array([0.0, h * self.unit_m, 0.0, w * self.unit_m, -c * self.unit_m, 0.0])


# --- loading ----------------------------------------------------------------------------------
def load_airframe(name_or_path: str | Path = "sih-quad") -> Airframe:
    """Load an airframe by shipped name (``"sih-quad"``) or by path to a YAML file."""
    path = _resolve(name_or_path, "airframes", "airframe")
    return _load(path, Airframe, "airframe")


def load_world_scale(name_or_path: str | Path = "paper") -> WorldScale:
    """Load a sim world file by shipped name (``"paper"``) or by path to a YAML file."""
    path = _resolve(name_or_path, "worlds", "sim world")
    return _load(path, WorldScale, "sim world")


def shipped_airframes() -> list[str]:
    """Names of the shipped airframes, sorted."""
    return sorted(p.stem for p in (resource_dir("sim") / "airframes").glob("*.yaml"))


def _load(path: Path, model: type[_Strict], what: str) -> Any:
    raw = read_yaml_mapping(path, AirframeError, f"{what} file")
    try:
        return model.model_validate(lists_to_tuples(raw))
    except ValidationError as err:
        raise AirframeError(describe_validation_error(err, str(path), f"{what} file")) from None


def _resolve(name_or_path: str | Path, folder: str, what: str) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise AirframeError(f"{candidate}: no such {what} file.")
        return candidate
    shipped_dir = resource_dir("sim") / folder
    shipped = shipped_dir / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    names = ", ".join(sorted(p.stem for p in shipped_dir.glob("*.yaml"))) or "none"
    raise AirframeError(
        f"No {what} named {str(name_or_path)!r}. Shipped: {names}; or pass a path to a .yaml file."
    )
