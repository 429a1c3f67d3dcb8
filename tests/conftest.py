"""Shared fixtures: the paper's profile, and a batched world cleared for hand-placed scenes."""

from __future__ import annotations

import os

import numba
import pytest

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import Profile, load_profile

# Worlds are stepped independently, so results do not depend on the thread count; one thread
# keeps the suite fast on a loaded machine, where numba's worker threads wait on each other.
# Set NUMBA_NUM_THREADS to test with more.
if "NUMBA_NUM_THREADS" not in os.environ:
    numba.set_num_threads(1)


@pytest.fixture(scope="session")
def profile() -> Profile:
    """The paper's mission, ``paper-2m1c`` (2 MUAVs, 1 CUAV, 16 x 16 workspace)."""
    return load_profile("paper-2m1c")


@pytest.fixture
def open_env(profile: Profile) -> BatchedEnv:
    """One world of ``paper-2m1c``, reset, with its obstacles switched off and no auto-reset.

    Tests place the UAVs by hand (``env.state.pos[0, j] = ...``) and step with zero actions,
    which hover, so every number in the scene is one the test chose.
    """
    env = BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False)
    env.reset(seeds=[0])
    env.state.cyl_on[:] = False
    env.state.box_on[:] = False
    return env
