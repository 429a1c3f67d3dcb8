"""Mission families: ranges that a training run draws its missions from, episode after episode.

    family = load_family("generalist")              # mission_profiles/families/generalist.yaml
    profile = family.draw(np.random.default_rng(7)) # one mission: a profile of the family
    padded = family.padded_profile()                # the largest team, the layout every draw shares

A family file (YAML, validated like a profile; every error names the file and the field) gives:

- ``base``: the profile every draw starts from (its rewards, energy, sensors, UAV parameters);
- ``teams``: ``muavs`` and ``cuavs`` ranges ``[lo, hi]`` (inclusive), drawn uniformly;
- ``pois.count``, ``obstacles.cylinders`` / ``obstacles.boxes`` counts, ``workspace.side`` (the
  square workspace's side, units; the start base stays in its corner): ranges drawn uniformly;
- ``events``: each kind independently, with its ``probability`` per mission and its ``step``
  range (and ``count`` of new PoIs, ``size`` of the pop-up obstacle, ``speed``/``gust``/``duration``
  of the wind, in a direction drawn per mission, ``duration`` of a team-link dropout).

Every draw uses the set observation layout, so each UAV's observation has the same layout for
every team and world of the family and one actor fits them all. Worlds of a batch are padded to
the family's largest team (:meth:`Family.padded_profile`): absent UAVs are never alive.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hgam_fly.config_files import describe_validation_error, lists_to_tuples, read_yaml_mapping
from hgam_fly.errors import FamilyError, ProfileError
from hgam_fly.profile import Profile, load_profile

FAMILY_DIR = "families"        # under the shipped mission_profiles folder


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _ordered(lo: float, hi: float, what: str) -> None:
    if lo > hi:
        raise ValueError(f"{what} range [{lo}, {hi}] is reversed; give [low, high]")


class IntRange(_Strict):
    """An inclusive integer range ``[lo, hi]``, written as a two-item list."""

    lo: int
    hi: int

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, v: Any) -> Any:
        if isinstance(v, tuple | list) and len(v) == 2:
            return {"lo": v[0], "hi": v[1]}
        if isinstance(v, int) and not isinstance(v, bool):
            return {"lo": v, "hi": v}
        return v

    @model_validator(mode="after")
    def _check(self) -> IntRange:
        _ordered(self.lo, self.hi, "the")
        return self

    def draw(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.lo, self.hi + 1))


class FloatRange(_Strict):
    """A range ``[lo, hi]`` drawn uniformly, written as a two-item list."""

    lo: float
    hi: float

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, v: Any) -> Any:
        if isinstance(v, tuple | list) and len(v) == 2:
            return {"lo": float(v[0]), "hi": float(v[1])}
        if isinstance(v, int | float) and not isinstance(v, bool):
            return {"lo": float(v), "hi": float(v)}
        return v

    @model_validator(mode="after")
    def _check(self) -> FloatRange:
        _ordered(self.lo, self.hi, "the")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.lo, self.hi))


class TeamRanges(_Strict):
    muavs: IntRange
    cuavs: IntRange

    @model_validator(mode="after")
    def _check(self) -> TeamRanges:
        if self.muavs.lo < 1 or self.cuavs.lo < 1:
            raise ValueError("a family's teams have at least one MUAV and one CUAV")
        if self.muavs.hi + self.cuavs.hi > 16:
            raise ValueError("the largest team of a family has at most 16 UAVs")
        return self


class PoiRanges(_Strict):
    count: IntRange


class ObstacleRanges(_Strict):
    cylinders: IntRange
    boxes: IntRange


class WorkspaceRanges(_Strict):
    side: FloatRange


class NewPoisDraw(_Strict):
    probability: Annotated[float, Field(ge=0.0, le=1.0)]
    step: IntRange
    count: IntRange


class ObstacleDraw(_Strict):
    probability: Annotated[float, Field(ge=0.0, le=1.0)]
    step: IntRange
    size: FloatRange
    shape: Literal["cylinder", "box"] = "cylinder"


class UavLostDraw(_Strict):
    probability: Annotated[float, Field(ge=0.0, le=1.0)]
    step: IntRange
    role: Literal["muav", "cuav", "any"] = "muav"


class WindDraw(_Strict):
    probability: Annotated[float, Field(ge=0.0, le=1.0)]
    step: IntRange
    speed: FloatRange                 # units per step (a full step is uav.step_length)
    gust: FloatRange = FloatRange(lo=0.0, hi=0.0)
    duration: IntRange | None = None  # None: to the end of the mission


class LinkDropoutDraw(_Strict):
    probability: Annotated[float, Field(ge=0.0, le=1.0)]
    step: IntRange
    duration: IntRange


class EventDraws(_Strict):
    new_pois: NewPoisDraw | None = None
    obstacle: ObstacleDraw | None = None
    uav_lost: UavLostDraw | None = None
    wind: WindDraw | None = None
    link_dropout: LinkDropoutDraw | None = None


class Family(_Strict):
    """A validated family file."""

    name: str
    description: str = ""
    base: str
    teams: TeamRanges
    pois: PoiRanges
    obstacles: ObstacleRanges
    workspace: WorkspaceRanges
    events: EventDraws = EventDraws()

    @property
    def max_team(self) -> str:
        return f"{self.teams.muavs.hi}m{self.teams.cuavs.hi}c"

    def base_profile(self) -> Profile:
        return load_profile(self.base, layout="set")

    def padded_profile(self) -> Profile:
        """The base with the family's largest team: the layout and array sizes every draw is padded to."""
        return self.base_profile().with_team(self.max_team)

    def draw(self, rng: np.random.Generator) -> Profile:
        """One mission of the family: team, PoI and obstacle counts, workspace and events drawn."""
        from hgam_fly.profile import _revalidate

        base = self.base_profile()
        m, c = self.teams.muavs.draw(rng), self.teams.cuavs.draw(rng)
        side = self.workspace.side.draw(rng)
        data = base.model_dump(mode="python")
        z = data["world"]["size"][2]
        data["team"] = {"muavs": m, "cuavs": c}
        data["world"]["size"] = (side, side, z)
        data["pois"]["count"] = self.pois.count.draw(rng)
        data["obstacles"]["cylinders"]["count"] = self.obstacles.cylinders.draw(rng)
        data["obstacles"]["boxes"]["count"] = self.obstacles.boxes.draw(rng)
        events: list[dict] = []
        ev = self.events
        if ev.new_pois is not None and rng.random() < ev.new_pois.probability:
            events.append({"kind": "new_pois", "step": ev.new_pois.step.draw(rng),
                           "count": ev.new_pois.count.draw(rng)})
        if ev.obstacle is not None and rng.random() < ev.obstacle.probability:
            events.append({"kind": "obstacle", "step": ev.obstacle.step.draw(rng), "shape": ev.obstacle.shape,
                           "size": ev.obstacle.size.draw(rng)})
        if ev.uav_lost is not None and rng.random() < ev.uav_lost.probability:
            role = ev.uav_lost.role if ev.uav_lost.role != "any" else ("muav" if rng.random() < m / (m + c) else "cuav")
            n = m if role == "muav" else c
            # never the last MUAV: a mission without one has nothing left to do
            if not (role == "muav" and m == 1):
                events.append({"kind": "uav_lost", "step": ev.uav_lost.step.draw(rng),
                               "uav": f"{role}_{int(rng.integers(0, n))}"})
        if ev.wind is not None and rng.random() < ev.wind.probability:
            events.append({"kind": "wind", "step": ev.wind.step.draw(rng), "speed": ev.wind.speed.draw(rng),
                           "direction_deg": float(rng.uniform(0.0, 360.0)), "gust": ev.wind.gust.draw(rng),
                           "duration": None if ev.wind.duration is None else ev.wind.duration.draw(rng)})
        if ev.link_dropout is not None and rng.random() < ev.link_dropout.probability:
            events.append({"kind": "link_dropout", "step": ev.link_dropout.step.draw(rng),
                           "duration": ev.link_dropout.duration.draw(rng)})
        data["events"] = tuple(sorted(events, key=lambda e: e["step"]))
        data["name"] = f"{self.name}-{m}m{c}c"
        return _revalidate(base, data)


def _resolve(name_or_path: str | Path) -> Path:
    from hgam_fly.resources import resource_dir

    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise FamilyError(f"{candidate}: no such family file.")
        return candidate
    shipped = resource_dir("mission_profiles") / FAMILY_DIR / f"{name_or_path}.yaml"
    if not shipped.is_file():
        known = sorted(p.stem for p in (resource_dir("mission_profiles") / FAMILY_DIR).glob("*.yaml"))
        raise FamilyError(f"no shipped family {name_or_path!r}; shipped: {', '.join(known) or 'none'}, "
                          "or give the path of a family YAML file.")
    return shipped


def load_family(name_or_path: str | Path) -> Family:
    """A family by shipped name (``"generalist"``) or by path to a YAML file, validated."""
    path = _resolve(name_or_path)
    raw = read_yaml_mapping(path, FamilyError, "family")
    try:
        family = Family.model_validate(lists_to_tuples(raw))
    except ValidationError as err:
        raise FamilyError(describe_validation_error(err, str(path), "family")) from None
    try:
        family.padded_profile()
    except ProfileError as err:
        raise FamilyError(f"{path}: field 'base' or 'teams': {err}") from None
    return family


__all__ = ["Family", "FamilyError", "load_family"]
