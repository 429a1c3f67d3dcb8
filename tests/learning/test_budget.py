"""A run's phases fitted into its budget: numbers worked out by hand, and what must always hold."""

import pytest

from hgam_fly.learning.budget import IMITATION_SHARE, RECIPE_BUDGET, fit_budget, imitation_cap, imitation_steps
from hgam_fly.learning.config import RECIPE, TrainConfig

EPISODE = 700          # paper-2m1c's time limit, steps


def recipe(budget: int, **kw) -> TrainConfig:
    settings = {k: v for k, v in RECIPE.items() if k != "budget"}
    return TrainConfig(budget=budget, **{**settings, **kw})


def test_the_recipe_share_is_the_recipes_own():
    # 7 rounds x 64 episodes x 700 steps = 313,600 of 450,000
    assert imitation_steps(recipe(RECIPE_BUDGET), EPISODE) == 313_600
    assert IMITATION_SHARE == pytest.approx(313_600 / 450_000, abs=0.005)


def test_the_recipe_budget_is_left_alone():
    cfg = recipe(RECIPE_BUDGET)
    fitted, notes = fit_budget(cfg, EPISODE)
    assert fitted == cfg and notes == []


def test_a_smoke_budget_of_20k():
    fitted, notes = fit_budget(recipe(20_000), EPISODE)
    # cap 14,000; one round of one batch of 16 episodes is 11,200 steps; two would be 22,400
    assert (fitted.dagger_rounds, fitted.dagger_episodes) == (0, 16)
    assert imitation_steps(fitted, EPISODE) == 11_200
    # updates x 11,200 / 313,600: 3000 -> 107
    assert (fitted.dagger_updates, fitted.critic_warmup) == (107, 107)
    # schedules longer than 20k x 20/450: 150k -> 6667, 100k -> 4444; 50 episodes -> 2
    assert (fitted.noise_decay_steps, fitted.bc_decay_steps, fitted.validate_every) == (6667, 6667, 4444)
    assert fitted.start_episodes == 2
    assert any("DAgger: 1 round of 16 episodes" in n for n in notes)


def test_a_budget_of_200k_keeps_the_rounds_with_fewer_episodes():
    fitted, _ = fit_budget(recipe(200_000), EPISODE)
    # cap 140,000: 7 rounds x 4 batches = 313,600 too many; 7 x 1 batch = 78,400 fits
    assert (fitted.dagger_rounds, fitted.dagger_episodes) == (6, 16)
    assert fitted.dagger_updates == 750                      # 3000 x 78,400 / 313,600
    # 150k and 100k are shorter than 200k: a choice, kept
    assert (fitted.noise_decay_steps, fitted.validate_every) == (150_000, 100_000)
    assert fitted.start_episodes == 22                       # 50 x 200/450


def test_a_schedule_shorter_than_the_budget_is_kept():
    fitted, _ = fit_budget(recipe(40_000, validate_every=10_000), EPISODE)
    assert fitted.validate_every == 10_000


def test_demonstrations_are_fitted_too():
    cfg = TrainConfig(budget=30_000, demo_policy="greedy", teacher=None)
    fitted, _ = fit_budget(cfg, EPISODE)
    # 128 demonstration episodes = 8 batches = 89,600 steps; cap 21,000 -> 1 batch
    assert fitted.demo_episodes == 16 and fitted.bc_updates == 375   # 3000 x 11,200 / 89,600


@pytest.mark.parametrize("budget", [16_000, 20_000, 50_000, 100_000, 300_000, 449_000])
def test_the_imitation_phase_fits_its_share(budget):
    cfg, _ = fit_budget(recipe(budget), EPISODE)
    one_batch = cfg.num_envs * EPISODE
    assert imitation_steps(cfg, EPISODE) <= max(imitation_cap(cfg), one_batch)
    assert imitation_steps(cfg, EPISODE) <= budget          # every budget here holds one batch
    assert cfg.budget == budget


def test_the_limit_cuts_a_small_run_inside_its_one_batch():
    from hgam_fly.learning.budget import imitation_limit

    cfg, _ = fit_budget(recipe(4_000, num_envs=4), EPISODE)
    assert imitation_steps(cfg, EPISODE) == 2_800         # one batch of 4 episodes, longer than the cap
    assert imitation_limit(cfg, EPISODE) == int(0.7 * 4_000)
    assert imitation_limit(recipe(RECIPE_BUDGET), EPISODE) == 315_000   # the recipe: its cap, above its 313,600
