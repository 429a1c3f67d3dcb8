"""Mission family files: validated with the field named, drawn reproducibly within their ranges."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.errors import FamilyError
from hgam_fly.family import load_family

GOOD = """
name: tiny
base: paper-2m1c
teams: {muavs: [1, 3], cuavs: [1, 2]}
pois: {count: [20, 40]}
obstacles: {cylinders: [0, 2], boxes: 1}
workspace: {side: [12.0, 14.0]}
events:
  new_pois: {probability: 1.0, step: [50, 60], count: [5, 5]}
  uav_lost: {probability: 1.0, step: [100, 200], role: cuav}
  wind: {probability: 1.0, step: [1, 10], speed: [0.01, 0.02], gust: 0.005}
  link_dropout: {probability: 1.0, step: [300, 310], duration: [20, 40]}
"""


def _write(tmp_path, text):
    path = tmp_path / "family.yaml"
    path.write_text(text)
    return path


def test_the_shipped_family_loads_and_pads_to_its_largest_team():
    family = load_family("generalist")
    assert family.max_team == "4m2c"
    padded = family.padded_profile()
    assert str(padded.team) == "4m2c" and padded.observation.layout == "set"


def test_draws_stay_in_their_ranges_and_repeat_with_the_seed(tmp_path):
    family = load_family(_write(tmp_path, GOOD))
    draws = [family.draw(np.random.default_rng(s)) for s in range(40)]
    for p in draws:
        assert 1 <= p.team.muavs <= 3 and 1 <= p.team.cuavs <= 2
        assert 20 <= p.pois.count <= 40 and p.obstacles.cylinders.count <= 2 and p.obstacles.boxes.count == 1
        assert 12.0 <= p.world.size[0] == p.world.size[1] <= 14.0
        assert p.observation.layout == "set"
        kinds = [e.kind for e in p.events]
        assert kinds == ["wind", "new_pois", "uav_lost", "link_dropout"]      # probability 1, in step order
        wind, drop = p.events[0], p.events[3]
        assert 0.01 <= wind.speed <= 0.02 and wind.gust == 0.005 and wind.duration is None
        assert 0.0 <= wind.direction_deg < 360.0 and 20 <= drop.duration <= 40
        assert p.events[1].count == 5 and 50 <= p.events[1].step <= 60
        assert p.events[2].uav.startswith("cuav_") and int(p.events[2].uav[5:]) < p.team.cuavs
    assert len({str(p.team) for p in draws}) == 6                      # every team of the ranges came up
    again = family.draw(np.random.default_rng(7))
    assert again.model_dump() == draws[7].model_dump()


@pytest.mark.parametrize(("change", "field"), [
    (("teams: {muavs: [1, 3], cuavs: [1, 2]}", "teams: {muavs: [3, 1], cuavs: [1, 2]}"), "teams.muavs"),
    (("pois: {count: [20, 40]}", "pois: {cout: [20, 40]}"), "pois.cout"),
    (("probability: 1.0, step: [50, 60]", "probability: 1.5, step: [50, 60]"), "events.new_pois.probability"),
    (("teams: {muavs: [1, 3], cuavs: [1, 2]}", "teams: {muavs: [0, 3], cuavs: [1, 2]}"), "teams"),
])
def test_a_bad_field_is_named(tmp_path, change, field):
    with pytest.raises(FamilyError, match=rf"field '{field}'"):
        load_family(_write(tmp_path, GOOD.replace(*change)))


def test_an_unknown_family_lists_the_shipped_ones():
    with pytest.raises(FamilyError, match="generalist"):
        load_family("no-such-family")
