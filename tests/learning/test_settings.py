"""`hgam-fly train --set FIELD=VALUE`: typed, nested, and refusing what does not exist."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

import numpy as np

from hgam_fly.learning.collect import shaped_reward
from hgam_fly.learning.config import TrainConfig, apply_setting
from hgam_fly.learning.train import imitation_weight


def test_settings_are_converted_to_the_fields_type():
    cfg = TrainConfig()
    apply_setting(cfg, "bc_floor=0.1")
    apply_setting(cfg, "dagger_rounds=6")
    apply_setting(cfg, "ddpg.lr_actor=5e-5")
    apply_setting(cfg, "teacher=greedy-cover")
    assert cfg.bc_floor == 0.1 and cfg.dagger_rounds == 6 and isinstance(cfg.dagger_rounds, int)
    assert cfg.ddpg.lr_actor == 5e-5 and cfg.teacher == "greedy-cover"
    apply_setting(cfg, "teacher=none")
    assert cfg.teacher is None
    apply_setting(cfg, "bc_floor_cuav=0.5")                      # an optional number, unset by default
    assert cfg.bc_floor_cuav == 0.5 and isinstance(cfg.bc_floor_cuav, float)
    apply_setting(cfg, "bc_floor_cuav=none")
    assert cfg.bc_floor_cuav is None
    apply_setting(cfg, "ddpg.set_encoder=none")                  # a word of a field that is never None
    assert cfg.ddpg.set_encoder == "none"


def test_the_imitation_weight_decays_to_each_roles_floor():
    cfg = TrainConfig(bc_weight=1.0, bc_floor=0.1, bc_decay_steps=150_000)
    assert imitation_weight(cfg, 0) == pytest.approx(1.0)
    assert imitation_weight(cfg, 75_000) == pytest.approx(0.1 + 0.9 * 0.5)     # 0.55
    assert imitation_weight(cfg, 600_000) == pytest.approx(0.1)               # held at the floor
    cfg.bc_floor_cuav = 0.5
    assert imitation_weight(cfg, 75_000) == pytest.approx((0.55, 0.5 + 0.5 * 0.5))
    assert imitation_weight(cfg, 600_000) == pytest.approx((0.1, 0.5))


@pytest.mark.parametrize("item, words", [("nonsense", "FIELD=VALUE"), ("bc_flor=1", "unknown setting"),
                                         ("ddpg.nope=1", "unknown setting"), ("x.y=1", "settings group"),
                                         ("batch=big", "takes a number")])
def test_bad_settings_name_the_problem(item, words):
    with pytest.raises(ValueError, match=words):
        apply_setting(TrainConfig(), item)


def test_the_depletion_penalty_lands_on_the_muav_that_ran_dry_only():
    reward = np.array([[0.5, -0.05, 1.6], [0.0, 0.1, 0.8]])     # 2 worlds, 2 MUAVs + 1 CUAV
    depleted = np.array([[False, True], [False, False]])
    out = shaped_reward(reward, depleted, 5.0)
    np.testing.assert_allclose(out, [[0.5, -5.05, 1.6], [0.0, 0.1, 0.8]])
    assert reward[0, 1] == -0.05                                  # the env's reward is left as it was
    assert TrainConfig().p_depleted == 0.0 == TrainConfig().p_depleted_cuav   # off unless asked for
    both = shaped_reward(reward, depleted, 5.0, 100.0)            # the CUAV of the world where it happened
    np.testing.assert_allclose(both, [[0.5, -5.05, -98.4], [0.0, 0.1, 0.8]])
