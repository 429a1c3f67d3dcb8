"""The external motion: positions from outside copied into the world, distances by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.dynamics.external import ExternalMotion
from hgam_fly.dynamics.motion import make_motion
from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import EnvUsageError
from hgam_fly.world.step import allocate_state


def test_move_copies_positions_and_reports_distances(profile):
    state = allocate_state(profile, 2)
    state.pos[:] = 1.0
    motion = make_motion("external", profile)
    assert isinstance(motion, ExternalMotion)
    with pytest.raises(EnvUsageError, match="set_positions"):
        motion.move(state, np.zeros((2, 3, 2)), np.array([0]))
    target = np.full((2, 3, 2), 1.0)
    target[0, 0] = (4.0, 5.0)           # 3-4-5: 5 units
    target[0, 1] = (1.0, 3.0)           # 2 units north
    target[1] = 9.0                     # world 1 is not stepped
    motion.set_positions(target)
    moved = motion.move(state, np.ones((2, 3, 2)), np.array([0]))      # actions are ignored
    np.testing.assert_allclose(moved, [[5.0, 2.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(state.pos[0], target[0])
    np.testing.assert_allclose(state.vel[0], [[3.0, 4.0], [0.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(state.pos[1], 1.0)

    # a measured path replaces the displacement; a lost UAV stays and flies nothing
    state.alive[0, 1] = False
    target = state.pos.copy()
    target[0, 0] += (0.1, 0.0)
    target[0, 1] = (7.0, 7.0)
    motion.set_positions(target, path=np.array([[0.25, 3.0, 0.0], [0.0, 0.0, 0.0]]))
    moved = motion.move(state, np.zeros((2, 3, 2)), np.array([0, 1]))
    np.testing.assert_allclose(moved[0], [0.25, 0.0, 0.0])
    np.testing.assert_allclose(state.pos[0, 1], (1.0, 3.0))
    np.testing.assert_allclose(state.vel[0, 1], 0.0)

    # positions are used once: another move leaves everyone where they are
    before = state.pos.copy()
    np.testing.assert_allclose(motion.move(state, np.zeros((2, 3, 2)), np.array([0, 1])), 0.0)
    np.testing.assert_allclose(state.pos, before)


def test_bad_positions_are_refused(profile):
    motion = ExternalMotion(profile)
    with pytest.raises(EnvUsageError, match="shape"):
        motion.set_positions(np.zeros((1, 2, 2)))
    with pytest.raises(EnvUsageError, match="NaN"):
        motion.set_positions(np.full((1, 3, 2), np.nan))
    with pytest.raises(EnvUsageError, match="non-negative"):
        motion.set_positions(np.zeros((1, 3, 2)), path=-np.ones((1, 3)))


def test_the_world_charges_the_external_distance(profile):
    env = BatchedEnv(profile, num_envs=1, motion="external", auto_reset=False)
    env.reset(seeds=[0])
    s = env.state
    s.poi_on[:] = False                 # nothing to collect: the energy spent is movement alone
    s.cyl_on[:] = False
    s.box_on[:] = False
    pos = s.pos.copy()
    pos[0, 0] += (0.0, 0.13)            # MUAV 0 flies one full step
    env.motion.set_positions(pos)
    env.step(np.zeros((1, 3, 2)))
    kappa = profile.energy.kappa
    np.testing.assert_allclose(s.e_con[0], [kappa * 0.13, 0.0], atol=1e-12)     # 1.8 * 0.13 = 0.234
    np.testing.assert_allclose(s.pos[0], pos[0])
    assert s.t[0] == 1
