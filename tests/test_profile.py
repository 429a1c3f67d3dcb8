"""Mission profiles (hgam_fly/profile.py): loading, team strings, the errors a user sees, and
the layouts every shipped profile draws."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hgam_fly.errors import ProfileError, TeamSpecError
from hgam_fly.profile import Profile, load_profile, parse_team
from hgam_fly.resources import resource_dir, shipped_profiles
from hgam_fly.world.layout import (
    TRAINING_SEED_BASE,
    episode_rng,
    points_clearance,
    sample_layout,
    training_episode_seed,
)

PAPER_YAML = resource_dir("mission_profiles") / "paper-2m1c.yaml"


def edited_profile(tmp_path: Path, edit) -> Path:
    """A copy of paper-2m1c.yaml with one edit applied to its parsed fields."""
    data = yaml.safe_load(PAPER_YAML.read_text(encoding="utf-8"))
    edit(data)
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


# --- the paper's profile -------------------------------------------------------------------------


def test_the_paper_profile_holds_the_paper_values(profile):
    assert str(profile.team) == "2m1c" and profile.team.size == 3
    assert profile.world.size == (16.0, 16.0, 3.0) and profile.world.max_steps == 700
    assert profile.pois.count == 100 and profile.pois.data == (0.0, 1.0) and profile.pois.collect_rate == 0.2
    assert (profile.muav.sensing_radius, profile.cuav.charging_radius, profile.uav.view_range) == (1.0, 1.5, 4.0)
    assert (profile.uav.radius, profile.uav.step_length) == (0.2, 0.13)
    assert (profile.rewards.muav.w_c, profile.rewards.muav.w_l, profile.rewards.cuav.w_e) == (0.5, 0.02, 1.6)
    assert profile.rewards.collision == 100.0 and profile.rewards.laser_warning == 2.0


def test_a_global_view_sees_the_whole_workspace_diagonal(profile):
    assert profile.view_range == 4.0
    assert profile.with_view("global").view_range == pytest.approx(16.0 * math.sqrt(2.0))
    assert load_profile("paper-2m1c-global").view_range == pytest.approx(16.0 * math.sqrt(2.0))


def test_a_bad_view_is_refused(profile):
    with pytest.raises(ProfileError, match="'local' or 'global'"):
        profile.with_view("wide")


def test_a_profile_loads_by_path_as_well_as_by_name():
    assert load_profile(PAPER_YAML) == load_profile("paper-2m1c")


# --- team strings --------------------------------------------------------------------------------


@pytest.mark.parametrize(("text", "muavs", "cuavs"), [("2m1c", 2, 1), ("10m3c", 10, 3), ("4M2C", 4, 2),
                                                      (" 3m0c ", 3, 0)])
def test_team_strings_are_muavs_then_cuavs(text, muavs, cuavs):
    team = parse_team(text)
    assert (team.muavs, team.cuavs) == (muavs, cuavs)
    assert str(team) == f"{muavs}m{cuavs}c"


@pytest.mark.parametrize("text", ["", "2m", "m1c", "2c1m", "2x1c", "-1m1c", "2m1c3", "two m one c",
                                  "0m1c", "255m0c", "200m55c"])
def test_bad_team_strings_raise_team_spec_error_quoting_them(text):
    with pytest.raises(TeamSpecError, match="Team") as err:
        parse_team(text)
    assert repr(text) in str(err.value)


def test_teams_fill_mavlinks_system_ids_and_no_more():
    assert parse_team("200m54c").size == 254 and parse_team("254m0c").size == 254


def test_a_team_override_replaces_the_profile_team():
    big = load_profile("paper-2m1c", team="4m2c")
    assert (big.team.muavs, big.team.cuavs) == (4, 2)
    assert big.pois == load_profile("paper-2m1c").pois


def test_a_team_override_that_breaks_an_event_is_refused():
    # paper-2m1c-dynamic loses muav_1, which a 1-MUAV team does not have
    with pytest.raises(ProfileError, match=r"events\[2\].*muav_1"):
        load_profile("paper-2m1c-dynamic", team="1m1c")


# --- errors name the file and the field ----------------------------------------------------------


def assert_names(err: pytest.ExceptionInfo, path: Path, field: str) -> None:
    message = str(err.value)
    assert str(path) in message, message
    assert f"field '{field}'" in message, message


def test_an_unknown_key_is_refused_naming_it(tmp_path):
    path = edited_profile(tmp_path, lambda d: d["uav"].update(colour="red"))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert_names(err, path, "uav.colour")
    assert "unknown field" in str(err.value)


def test_a_string_for_a_number_is_refused_naming_the_field(tmp_path):
    path = edited_profile(tmp_path, lambda d: d["uav"].update(radius="0.2"))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert_names(err, path, "uav.radius")
    assert "'0.2'" in str(err.value)        # the value it got


def test_a_negative_radius_is_refused_naming_the_field(tmp_path):
    path = edited_profile(tmp_path, lambda d: d["muav"].update(sensing_radius=-1.0))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert_names(err, path, "muav.sensing_radius")
    assert "greater than 0" in str(err.value)


def test_an_out_of_range_field_inside_a_list_is_named_by_index(tmp_path):
    path = edited_profile(tmp_path, lambda d: d["obstacles"]["cylinders"].update(radius=[0.5, -1.2]))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert_names(err, path, "obstacles.cylinders.radius.1")


def test_a_bad_team_string_in_the_yaml_is_refused_naming_the_field(tmp_path):
    path = edited_profile(tmp_path, lambda d: d.update(team="2x1c"))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert_names(err, path, "team")
    assert "'2x1c'" in str(err.value)


def test_a_missing_section_is_refused_naming_it(tmp_path):
    path = edited_profile(tmp_path, lambda d: d.pop("energy"))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert_names(err, path, "energy")
    assert "missing" in str(err.value)


def test_an_initial_battery_above_the_maximum_is_refused(tmp_path):
    path = edited_profile(tmp_path, lambda d: d["energy"].update(battery_initial=150.0))
    with pytest.raises(ProfileError, match=r"battery_initial 150\.0 exceeds battery_max 100\.0") as err:
        load_profile(path)
    assert_names(err, path, "energy")


def test_every_problem_is_listed(tmp_path):
    def two_problems(d):
        d["uav"]["radius"] = -0.2
        d["pois"]["count"] = 0
    path = edited_profile(tmp_path, two_problems)
    with pytest.raises(ProfileError, match=r"2 problem\(s\)") as err:
        load_profile(path)
    assert_names(err, path, "uav.radius")
    assert_names(err, path, "pois.count")


def test_a_file_that_is_not_yaml_or_not_a_mapping_is_refused(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("team: [2m1c\n", encoding="utf-8")
    with pytest.raises(ProfileError, match="not valid YAML") as err:
        load_profile(bad)
    assert str(bad) in str(err.value)
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ProfileError, match="mapping"):
        load_profile(listed)


def test_an_unknown_profile_name_lists_the_shipped_ones(tmp_path):
    with pytest.raises(ProfileError, match="paper-2m1c"):
        load_profile("no-such-mission")
    with pytest.raises(ProfileError, match="no such profile file"):
        load_profile(tmp_path / "missing.yaml")


# --- every shipped profile loads and draws sound layouts -----------------------------------------


def test_the_shipped_profiles_are_the_expected_ones():
    assert {"paper-2m1c", "paper-2m1c-global", "paper-2m1c-dynamic"} <= set(shipped_profiles())


@pytest.mark.parametrize("name", shipped_profiles())
def test_every_shipped_profile_loads_and_draws_layouts_clear_of_the_start(name):
    profile: Profile = load_profile(name)
    assert profile.name == name
    width, height, _ = profile.world.size
    obs, pois = profile.obstacles, profile.pois
    x0, y0, x1, y1 = profile.world.start_region
    for seed in range(21):
        lay = sample_layout(profile, episode_rng(seed))
        assert lay.cylinders.shape == (obs.cylinders.count, 3)
        assert lay.boxes.shape == (obs.boxes.count, 4)
        assert lay.start.shape == (profile.team.size, 2)
        assert lay.poi_pos.shape == (pois.count + profile.extra_pois, 2)
        # the team starts in its start region
        assert ((lay.start >= (x0, y0)) & (lay.start <= (x1, y1))).all()
        # no obstacle comes nearer a start position than clearance_from_start
        assert (points_clearance(lay.start, lay.cylinders, lay.boxes) >= obs.clearance_from_start).all()
        # obstacles lie inside the workspace
        c, bx = lay.cylinders, lay.boxes
        assert ((c[:, :2] - c[:, 2:3] >= 0) & (c[:, :2] + c[:, 2:3] <= (width, height))).all()
        assert ((bx[:, :2] - bx[:, 2:] >= 0) & (bx[:, :2] + bx[:, 2:] <= (width, height))).all()
        # PoIs lie inside the workspace, clear of the initial obstacles, with data in range
        assert ((lay.poi_pos >= 0) & (lay.poi_pos <= (width, height))).all()
        assert (points_clearance(lay.poi_pos, lay.cylinders, lay.boxes) >= pois.clearance).all()
        assert ((lay.poi_data >= pois.data[0]) & (lay.poi_data <= pois.data[1])).all()
        assert (lay.poi_appear[: pois.count] == 0).all()


def test_a_layout_is_a_function_of_its_seed(profile):
    a, b = sample_layout(profile, episode_rng(4)), sample_layout(profile, episode_rng(4))
    other = sample_layout(profile, episode_rng(5))
    for field in ("cylinders", "boxes", "poi_pos", "poi_data", "start"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.poi_pos, other.poi_pos)


def test_training_seeds_never_meet_evaluation_seeds():
    # evaluation seeds are below 2**32; every training episode of every run is at or above it
    assert training_episode_seed(0, 0) == TRAINING_SEED_BASE == 2**32
    seeds = {training_episode_seed(r, e) for r in (0, 1, 2**20 - 1) for e in (0, 1, 2**32 - 1)}
    assert min(seeds) >= 2**32
    assert len(seeds) == 9      # no two (run, episode) pairs share a seed


def test_a_profile_asking_for_more_obstacles_than_fit_is_refused(tmp_path):
    def crowded(d):
        # centres 1.2 + 6 + 1.2 = 8.4 apart within [1.2, 14.8]^2: at most 2 x 2 fit, 5 are asked for
        d["obstacles"]["cylinders"] = {"count": 5, "radius": [1.2, 1.2]}
        d["obstacles"]["spacing"] = 6.0
    profile = load_profile(edited_profile(tmp_path, crowded))
    with pytest.raises(ProfileError, match="could not place"):
        sample_layout(profile, episode_rng(0))


def test_neighbour_slots_in_the_set_layout_loads_with_a_warning_naming_its_replacement(tmp_path):
    import warnings

    from hgam_fly.errors import ProfileWarning

    text = (resource_dir("mission_profiles") / "paper-2m1c.yaml").read_text()
    text = text.replace("  view: local", "  view: local\n  layout: set", 1)
    path = tmp_path / "set.yaml"
    path.write_text(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        profile = load_profile(path)
    assert profile.observation.layout == "set" and profile.observation.neighbour_slots == 0
    messages = [str(w.message) for w in caught if issubclass(w.category, ProfileWarning)]
    assert len(messages) == 1 and "neighbour_slots" in messages[0] and "node of the actor's set" in messages[0]
