"""The layout kernel's Python source draws the layouts the compiled kernel does, bit for bit, so the
mission world of ``sim`` and ``fly`` (which draws its one layout in Python, saving the compile on a
first run) flies the episode that ``eval`` flies."""

import numpy as np
import pytest

from hgam_fly.mission.world import MissionWorld
from hgam_fly.profile import load_profile
from hgam_fly.resources import resource_dir
from hgam_fly.world.layout import episode_rng, sample_layout

PROFILES = sorted(p.stem for p in resource_dir("mission_profiles").glob("*.yaml"))
FIELDS = ("cylinders", "boxes", "poi_pos", "poi_data", "poi_appear", "start")


@pytest.mark.parametrize("name", PROFILES)
def test_python_and_compiled_kernels_draw_the_same_layouts(name):
    profile = load_profile(name)
    for seed in (0, 1, 2, 3, 10_000, 2**32 + 5):
        compiled = sample_layout(profile, episode_rng(seed))
        python = sample_layout(profile, episode_rng(seed), python=True)
        for field in FIELDS:
            np.testing.assert_array_equal(getattr(python, field), getattr(compiled, field), err_msg=f"{name} {field}")


def test_the_mission_world_starts_the_episode_eval_flies():
    profile = load_profile("paper-2m1c")
    world = MissionWorld("paper-2m1c", 7)
    lay = sample_layout(profile, episode_rng(7))
    np.testing.assert_array_equal(world.env.state.poi_pos[0, : len(lay.poi_pos)], lay.poi_pos)
    np.testing.assert_array_equal(world.env.state.cyl[0, : len(lay.cylinders)], lay.cylinders)
