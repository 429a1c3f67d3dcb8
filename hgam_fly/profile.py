"""Mission profiles: the typed, validated description of one mission family.

A profile is a YAML file (``mission_profiles/<name>.yaml``) read into :class:`Profile`. Every
parameter of the world, the rewards and the observation lives here and nowhere else. Loading
refuses unknown keys, wrong types and out-of-range values with a :class:`ProfileError` whose
message names the file, the field and what was expected.

Units: positions and lengths in mission units (the paper's workspace is 16 x 16 x 3 units), time
in steps, energy in battery units (``energy.battery_max`` is a full battery), data in data units
(each PoI starts with ``pois.data`` data).

The team string ``<M>m<C>c`` (``2m1c``, ``4m2c``) is read by :func:`parse_team` and overrides a
profile's team through :meth:`Profile.with_team`.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hgam_fly.config_files import describe_validation_error, lists_to_tuples, read_yaml_mapping
from hgam_fly.errors import ProfileError, ProfileWarning, TeamSpecError
from hgam_fly.resources import resource_dir, shipped_profiles

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _check_range(name: str, lo: float, hi: float) -> None:
    if lo > hi:
        raise ValueError(f"{name} must be [low, high] with low <= high, got [{lo}, {hi}]")


MAX_TEAM = 254   # MAVLink system ids 1..254 (255 is the ground station's): UAV i flies as system i + 1


class Team(_Strict):
    muavs: Annotated[int, Field(ge=1, le=MAX_TEAM)]
    cuavs: Annotated[int, Field(ge=0, le=MAX_TEAM - 1)]

    @model_validator(mode="after")
    def _fits_mavlink(self) -> Team:
        if self.muavs + self.cuavs > MAX_TEAM:
            raise ValueError(f"{self.muavs + self.cuavs} UAVs: at most {MAX_TEAM} fit MAVLink's system ids")
        return self

    @property
    def size(self) -> int:
        return self.muavs + self.cuavs

    def __str__(self) -> str:
        return f"{self.muavs}m{self.cuavs}c"


_TEAM_RE = re.compile(r"^\s*(\d+)\s*m\s*(\d+)\s*c\s*$", re.IGNORECASE)


def parse_team(text: str) -> Team:
    """Read a team string ``<M>m<C>c``: ``"2m1c"`` is 2 MUAVs and 1 CUAV."""
    match = _TEAM_RE.match(text)
    if match is None:
        raise TeamSpecError(
            f"Team {text!r} is not of the form <M>m<C>c, e.g. '2m1c' (2 MUAVs, 1 CUAV) or '4m2c'."
        )
    muavs, cuavs = int(match.group(1)), int(match.group(2))
    try:
        return Team(muavs=muavs, cuavs=cuavs)
    except ValidationError as err:
        raise TeamSpecError(
            f"Team {text!r} is out of range: it needs at least 1 MUAV and at most {MAX_TEAM} UAVs in all "
            f"({err.errors()[0]['msg']})."
        ) from None


class WorldSpec(_Strict):
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat]
    max_steps: Annotated[int, Field(ge=1, le=100_000)]
    altitude: tuple[NonNegFloat, NonNegFloat]
    start_region: tuple[float, float, float, float]

    @model_validator(mode="after")
    def _inside(self) -> WorldSpec:
        _check_range("altitude", *self.altitude)
        if self.altitude[1] > self.size[2]:
            raise ValueError(f"altitude high {self.altitude[1]} is above the ceiling {self.size[2]}")
        x0, y0, x1, y1 = self.start_region
        if not (0 <= x0 < x1 <= self.size[0] and 0 <= y0 < y1 <= self.size[1]):
            raise ValueError(
                f"start_region {list(self.start_region)} must be [x0, y0, x1, y1] inside the "
                f"workspace 0..{self.size[0]} x 0..{self.size[1]} with x0 < x1 and y0 < y1"
            )
        return self


class UavSpec(_Strict):
    radius: PositiveFloat
    step_length: PositiveFloat
    hover_below_norm: Fraction
    full_step_norm: Fraction
    view_range: PositiveFloat

    @model_validator(mode="after")
    def _ramp(self) -> UavSpec:
        if self.full_step_norm <= self.hover_below_norm:
            raise ValueError(f"full_step_norm {self.full_step_norm} must exceed hover_below_norm "
                             f"{self.hover_below_norm}")
        return self


class MuavSpec(_Strict):
    sensing_radius: PositiveFloat


class CuavSpec(_Strict):
    charging_radius: PositiveFloat
    charge_per_step: PositiveFloat


class PoiSpec(_Strict):
    count: Annotated[int, Field(ge=1, le=10_000)]
    radius: PositiveFloat
    data: tuple[NonNegFloat, PositiveFloat]
    collect_rate: PositiveFloat
    clearance: NonNegFloat

    @model_validator(mode="after")
    def _range(self) -> PoiSpec:
        _check_range("data", *self.data)
        return self


class EnergySpec(_Strict):
    battery_max: PositiveFloat
    battery_initial: PositiveFloat
    beta: NonNegFloat
    kappa: NonNegFloat

    @model_validator(mode="after")
    def _initial(self) -> EnergySpec:
        if self.battery_initial > self.battery_max:
            raise ValueError(
                f"battery_initial {self.battery_initial} exceeds battery_max {self.battery_max}"
            )
        return self


class CylinderSpec(_Strict):
    count: Annotated[int, Field(ge=0, le=64)]
    radius: tuple[PositiveFloat, PositiveFloat]

    @model_validator(mode="after")
    def _range(self) -> CylinderSpec:
        _check_range("radius", *self.radius)
        return self


class BoxSpec(_Strict):
    count: Annotated[int, Field(ge=0, le=64)]
    half_size: tuple[PositiveFloat, PositiveFloat]

    @model_validator(mode="after")
    def _range(self) -> BoxSpec:
        _check_range("half_size", *self.half_size)
        return self


class ObstacleSpec(_Strict):
    cylinders: CylinderSpec
    boxes: BoxSpec
    clearance_from_start: NonNegFloat
    spacing: NonNegFloat


class SensorSpec(_Strict):
    laser_beams: Annotated[int, Field(ge=1, le=360)]
    laser_warning: NonNegFloat


class ObservationSpecConfig(_Strict):
    view: Literal["local", "global"]
    # slots: fixed neighbour slots and the CUAV's per-MUAV team block (the size changes with the
    # team); set: every other UAV it knows of as a node of a masked set, the same layout for any team
    layout: Literal["slots", "set"] = "slots"
    poi_slots: Annotated[int, Field(ge=0, le=64)]
    neighbour_slots: Annotated[int, Field(ge=0, le=64)] = 0
    sectors: Annotated[int, Field(ge=0, le=64)]
    coverage_grid: Annotated[int, Field(ge=0, le=32)] = 0


class MuavRewardSpec(_Strict):
    w_c: NonNegFloat
    w_l: NonNegFloat
    w_approach: NonNegFloat
    p_idle: NonNegFloat
    p_dilemma: NonNegFloat


class CuavRewardSpec(_Strict):
    w_e: NonNegFloat
    w_f: Fraction
    w_d: NonNegFloat
    w_u: NonNegFloat
    plow: NonNegFloat
    critical_battery: Fraction
    critical_factor: Annotated[float, Field(ge=1)]


class RewardSpec(_Strict):
    muav: MuavRewardSpec
    cuav: CuavRewardSpec
    collision: NonNegFloat
    laser_warning: NonNegFloat


class DilemmaSpec(_Strict):
    window: Annotated[int, Field(ge=2, le=1000)]


class NewPoisEvent(_Strict):
    kind: Literal["new_pois"]
    step: Annotated[int, Field(ge=1)]
    count: Annotated[int, Field(ge=1, le=10_000)]
    region: tuple[float, float, float, float] | None = None


class ObstacleEvent(_Strict):
    kind: Literal["obstacle"]
    step: Annotated[int, Field(ge=1)]
    shape: Literal["cylinder", "box"]
    size: PositiveFloat
    at: tuple[float, float] | None = None


class UavLostEvent(_Strict):
    kind: Literal["uav_lost"]
    step: Annotated[int, Field(ge=1)]
    uav: Annotated[str, Field(pattern=r"^(muav|cuav)_\d+$")]


class WindEvent(_Strict):
    """From ``step`` on (for ``duration`` steps, None: to the end) every UAV's kinematic step drifts
    by a wind of ``speed`` units per step towards ``direction_deg`` (world angle; None: drawn per
    episode), plus a gust: an Ornstein-Uhlenbeck velocity of ``gust`` units per step (its standard
    deviation) and a correlation time of ``gust_steps`` steps. The drift costs no energy."""

    kind: Literal["wind"]
    step: Annotated[int, Field(ge=1)]
    speed: NonNegFloat
    direction_deg: float | None = None
    gust: NonNegFloat = 0.0
    gust_steps: PositiveFloat = 20.0
    duration: Annotated[int, Field(ge=1)] | None = None


class LinkDropoutEvent(_Strict):
    """From ``step`` for ``duration`` steps the team link carries nothing: every UAV knows its mates
    (positions, velocities, energy) as they were when the link dropped."""

    kind: Literal["link_dropout"]
    step: Annotated[int, Field(ge=1)]
    duration: Annotated[int, Field(ge=1)]


Event = Annotated[NewPoisEvent | ObstacleEvent | UavLostEvent | WindEvent | LinkDropoutEvent,
                  Field(discriminator="kind")]
EVENT_KINDS = ("new_pois", "obstacle", "uav_lost", "wind", "link_dropout")


class Profile(_Strict):
    """One mission family: world, team, energy, rewards, observation, events."""

    name: str
    description: str
    team: Team
    world: WorldSpec
    uav: UavSpec
    muav: MuavSpec
    cuav: CuavSpec
    pois: PoiSpec
    energy: EnergySpec
    obstacles: ObstacleSpec
    sensors: SensorSpec
    observation: ObservationSpecConfig
    rewards: RewardSpec
    dilemma: DilemmaSpec
    events: tuple[Event, ...] = ()

    @model_validator(mode="after")
    def _events_fit(self) -> Profile:
        for i, event in enumerate(self.events):
            if event.step > self.world.max_steps:
                raise ValueError(
                    f"events[{i}] at step {event.step} is after the last step {self.world.max_steps}"
                )
            if isinstance(event, UavLostEvent):
                role, index = event.uav.split("_")
                count = self.team.muavs if role == "muav" else self.team.cuavs
                if int(index) >= count:
                    raise ValueError(
                        f"events[{i}] loses {event.uav}, but the team {self.team} has only "
                        f"{count} {role.upper()}s (indices 0..{count - 1})"
                    )
        return self

    # --- derived quantities ---------------------------------------------------------------
    @property
    def extra_pois(self) -> int:
        """PoI slots kept inactive until a ``new_pois`` event fills them."""
        return sum(e.count for e in self.events if isinstance(e, NewPoisEvent))

    @property
    def extra_cylinders(self) -> int:
        return sum(1 for e in self.events if isinstance(e, ObstacleEvent) and e.shape == "cylinder")

    @property
    def extra_boxes(self) -> int:
        return sum(1 for e in self.events if isinstance(e, ObstacleEvent) and e.shape == "box")

    @property
    def view_range(self) -> float:
        """How far a UAV sees: ``uav.view_range`` locally, the whole workspace globally."""
        if self.observation.view == "global":
            w, h, _ = self.world.size
            return float((w * w + h * h) ** 0.5)
        return self.uav.view_range

    def with_team(self, team: Team | str) -> Profile:
        """A copy with another team (``"4m2c"`` or a :class:`Team`), re-validated."""
        if isinstance(team, str):
            team = parse_team(team)
        return _revalidate(self, {"team": team.model_dump()})

    def without_events(self) -> Profile:
        """A copy of the static world: the same layout rules, no events."""
        return _revalidate(self, {"events": ()})

    def with_view(self, view: str) -> Profile:
        """A copy with ``observation.view`` set to ``"local"`` or ``"global"``."""
        if view not in ("local", "global"):
            raise ProfileError(f"view must be 'local' or 'global', got {view!r}.")
        obs = self.observation.model_dump()
        obs["view"] = view
        return _revalidate(self, {"observation": obs})


    def with_layout(self, layout: str) -> Profile:
        """A copy with ``observation.layout`` set to ``"slots"`` or ``"set"``."""
        if layout not in ("slots", "set"):
            raise ProfileError(f"observation layout must be 'slots' or 'set', got {layout!r}.")
        obs = self.observation.model_dump()
        obs["layout"] = layout
        if layout == "set":
            obs["neighbour_slots"] = 0      # no meaning there: every UAV known is a node
        return _revalidate(self, {"observation": obs})


def write_profile(profile: Profile, path: str | Path) -> Path:
    """Write ``profile`` as a YAML profile file that :func:`load_profile` reads back equal (for
    processes that take a profile by path: a team or layout override handed to flying agents)."""
    import yaml

    path = Path(path)
    text = yaml.safe_dump(profile.model_dump(mode="json"), sort_keys=False)
    path.write_text(f"# {profile.name} as run: written by hgam-fly, not edited by hand\n{text}", encoding="utf-8")
    return path


def _revalidate(profile: Profile, changes: dict[str, Any]) -> Profile:
    data = profile.model_dump(mode="python")
    data.update(changes)
    return _validate(data, source=f"profile {profile.name!r} (modified)")


def _team_from_yaml(raw: Any, source: str) -> Any:
    if isinstance(raw, str):
        try:
            return parse_team(raw).model_dump()
        except TeamSpecError as err:
            raise ProfileError(f"{source}: field 'team': {err}") from None
    return raw


def _validate(data: dict[str, Any], source: str) -> Profile:
    try:
        return Profile.model_validate(lists_to_tuples(data))
    except ValidationError as err:
        raise ProfileError(describe_validation_error(err, source, "profile")) from None


def load_profile(name_or_path: str | Path, team: str | None = None, view: str | None = None,
                 layout: str | None = None) -> Profile:
    """Load a profile by shipped name (``"paper-2m1c"``) or by path to a YAML file.

    ``team`` (``"4m2c"``), ``view`` (``"local"``/``"global"``) and ``layout`` (``"slots"``/``"set"``)
    override the file's values.
    """
    path = _resolve(name_or_path)
    raw = read_yaml_mapping(path, ProfileError, "profile")
    if "team" in raw:
        raw["team"] = _team_from_yaml(raw["team"], str(path))
    obs = raw.get("observation")
    if isinstance(obs, dict) and obs.get("layout") == "set" and obs.get("neighbour_slots"):
        warnings.warn(f"{path}: observation.neighbour_slots has no meaning in the set layout, where every "
                      "UAV in view (and, for a CUAV, every MUAV on the team link) is a node of the actor's "
                      "set; it is ignored. Remove it.", ProfileWarning, stacklevel=2)
        obs["neighbour_slots"] = 0
    profile = _validate(raw, source=str(path))
    if team is not None:
        profile = profile.with_team(team)
    if view is not None:
        profile = profile.with_view(view)
    if layout is not None:
        profile = profile.with_layout(layout)
    return profile


def _resolve(name_or_path: str | Path) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise ProfileError(f"{candidate}: no such profile file.")
        return candidate
    shipped = resource_dir("mission_profiles") / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    raise ProfileError(
        f"No profile named {str(name_or_path)!r}. Shipped profiles: {', '.join(shipped_profiles())}; "
        "or pass a path to a .yaml file."
    )
