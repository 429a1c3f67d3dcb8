"""BatchedEnv: reproducible episodes, batch-independent layouts, auto-reset, usage errors, events."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.env.batched import BatchedEnv, Observation, StepResult
from hgam_fly.errors import EnvUsageError
from hgam_fly.profile import ObstacleEvent, Profile, UavLostEvent, load_profile
from hgam_fly.world.geometry import beam_directions
from hgam_fly.world.layout import TRAINING_SEED_BASE, points_clearance, training_episode_seed
from hgam_fly.world.metrics import METRICS
from hgam_fly.world.observation import NEIGHBOUR_FEATURES, TEAM_FEATURES
from hgam_fly.world.step import TERMS

OBS_FIELDS = ("muav", "cuav", "graph", "graph_mask", "alive")


@pytest.fixture(scope="module")
def paper() -> Profile:
    return load_profile("paper-2m1c")


@pytest.fixture(scope="module")
def dynamic() -> Profile:
    return load_profile("paper-2m1c-dynamic")


def with_max_steps(profile: Profile, max_steps: int) -> Profile:
    return profile.model_copy(update={"world": profile.world.model_copy(update={"max_steps": max_steps})})


def random_actions(rng: np.random.Generator, env: BatchedEnv) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (env.num_envs, env.n_uav, 2))


def wander(env: BatchedEnv, obs: Observation, rng: np.random.Generator) -> np.ndarray:
    """Fly along the most open laser beam, a little at random: episodes last a few hundred steps."""
    dirs = beam_directions(env.profile.sensors.laser_beams)
    lasers = np.concatenate([obs.muav[..., env.specs["muav"].slice("laser")],
                             obs.cuav[..., env.specs["cuav"].slice("laser")]], axis=1)
    smooth = lasers + 0.5 * (np.roll(lasers, 1, -1) + np.roll(lasers, -1, -1))
    return dirs[(smooth + 0.2 * rng.random(smooth.shape)).argmax(-1)]


def assert_obs_equal(a: Observation, b: Observation, world_a: slice | int = slice(None),
                     world_b: slice | int = slice(None)) -> None:
    for name in OBS_FIELDS:
        np.testing.assert_array_equal(getattr(a, name)[world_a], getattr(b, name)[world_b], err_msg=name)


def assert_result_equal(a: StepResult, b: StepResult) -> None:
    assert_obs_equal(a.obs, b.obs)
    for name in ("reward", "terminated", "truncated", "terms"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert [(e.env, e.seed, e.length, e.cause, e.metrics) for e in a.episodes] == \
           [(e.env, e.seed, e.length, e.cause, e.metrics) for e in b.episodes]


# --- reproducibility -------------------------------------------------------------------------
def test_same_run_seed_gives_bit_identical_episodes(paper: Profile) -> None:
    envs = [BatchedEnv(paper, num_envs=4, seed=3) for _ in range(2)]
    assert_obs_equal(envs[0].reset(), envs[1].reset())
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(300):
        actions = random_actions(rng, envs[0])
        a, b = envs[0].step(actions), envs[1].step(actions)
        assert_result_equal(a, b)
        ended += len(a.episodes)
    assert ended >= 4, "random flight should end (and auto-reset) several episodes in 300 steps"
    other = BatchedEnv(paper, num_envs=4, seed=4).reset()
    assert not np.array_equal(other.muav, envs[0].reset().muav)


def test_layout_depends_only_on_the_episode_seed(paper: Profile) -> None:
    pair, alone = BatchedEnv(paper, num_envs=2, seed=1), BatchedEnv(paper, num_envs=1, seed=2)
    obs_pair, obs_alone = pair.reset(seeds=[7, 8]), alone.reset(seeds=[7])
    assert_obs_equal(obs_pair, obs_alone, 0, 0)
    for name in ("pos", "poi_pos", "poi_data", "cyl", "box"):
        np.testing.assert_array_equal(getattr(pair.state, name)[0], getattr(alone.state, name)[0])
    assert not np.array_equal(pair.state.poi_pos[0], pair.state.poi_pos[1])
    rng, other_rng = np.random.default_rng(0), np.random.default_rng(1)
    restarts = 0
    for _ in range(250):
        mine = wander(alone, obs_alone, rng)
        actions = np.concatenate([mine, random_actions(other_rng, alone)])  # world 1 crashes and restarts
        r_pair, r_alone = pair.step(actions), alone.step(mine)
        assert not r_alone.episodes, "episode 7 should outlast the comparison"
        assert_obs_equal(r_pair.obs, r_alone.obs, 0, 0)
        np.testing.assert_array_equal(r_pair.terms[0], r_alone.terms[0])
        assert not r_pair.terminated[0] and not r_pair.truncated[0]
        restarts += len(r_pair.episodes)
        obs_alone = r_alone.obs
    assert restarts >= 1


# --- episode ends ---------------------------------------------------------------------------
def test_auto_reset_restarts_ended_worlds_and_reports_them(paper: Profile) -> None:
    env = BatchedEnv(paper, num_envs=4, seed=5)
    env.reset()
    started = 4
    rng = np.random.default_rng(3)
    returns = np.zeros((4, env.n_uav))
    records = 0
    for _ in range(150):
        t_before, seed_before = env.state.t.copy(), env.episode_seed.copy()
        result = env.step(random_actions(rng, env))
        returns += result.reward
        np.testing.assert_allclose(result.reward, result.terms.sum(-1), atol=1e-12)
        ended = np.flatnonzero(result.terminated | result.truncated)
        assert [e.env for e in result.episodes] == ended.tolist()
        for e in result.episodes:
            b = e.env
            records += 1
            assert e.seed == seed_before[b]
            assert e.length == t_before[b] + 1
            assert e.terminated == bool(result.terminated[b])
            assert e.cause in ("collision", "depleted") if e.terminated else e.cause == "time limit"
            assert set(e.metrics) == set(METRICS)
            assert 0.0 <= e.metrics["C"] <= 1.0 and 0.0 <= e.metrics["D"] <= 1.0
            np.testing.assert_allclose(e.returns, returns[b], rtol=1e-12)
            returns[b] = 0.0
            # restarted at once, as the run's next training episode
            assert env.state.t[b] == 0 and not env.done[b]
            assert env.episode_seed[b] == training_episode_seed(5, started)
            started += 1
            fresh = BatchedEnv(paper, num_envs=1).reset(seeds=[int(env.episode_seed[b])])
            assert_obs_equal(result.obs, fresh, b, 0)
            row = int(np.flatnonzero(result.final_envs == b)[0])
            assert not np.array_equal(result.final.muav[row], result.obs.muav[b])
        if result.final is not None:
            ended = np.flatnonzero(result.terminated | result.truncated)
            assert result.final_envs.tolist() == ended.tolist()
            assert result.final.muav.shape[0] == len(ended)
    assert records >= 3


def test_time_limit_truncates(paper: Profile) -> None:
    short = with_max_steps(paper, 5)
    env = BatchedEnv(short, num_envs=2, seed=0, auto_reset=False)
    env.reset()
    hover = np.zeros((2, env.n_uav, 2))
    for _ in range(4):
        result = env.step(hover)
        assert not result.truncated.any() and not result.episodes
    result = env.step(hover)
    assert result.truncated.all() and not result.terminated.any()
    assert [(e.length, e.cause, e.terminated) for e in result.episodes] == [(5, "time limit", False)] * 2
    for e in result.episodes:
        # D: the CUAV's share of the 5 steps spent storing energy
        assert e.metrics["D"] == env.state.c_active[e.env, 0] / 5
    result = env.step(hover)  # every world frozen: nothing runs, nothing fails
    assert not result.episodes and not result.reward.any()
    np.testing.assert_array_equal(env.state.t, [5, 5])
    restarting = BatchedEnv(short, num_envs=2, seed=0)
    restarting.reset()
    for _ in range(6):
        restarting.step(hover)
    np.testing.assert_array_equal(restarting.state.t, [1, 1])


def test_without_auto_reset_ended_worlds_freeze(paper: Profile) -> None:
    env = BatchedEnv(paper, num_envs=3, seed=0, auto_reset=False)
    env.reset(seeds=[0, 1, 2])
    rng = np.random.default_rng(0)
    while not env.done.any():
        result = env.step(random_actions(rng, env))
    frozen = np.flatnonzero(env.done)
    assert [e.env for e in result.episodes] == frozen.tolist()
    t, pos, obs = env.state.t.copy(), env.state.pos.copy(), result.obs
    for k in range(1, 11):
        running = ~env.done
        result = env.step(random_actions(rng, env))
        np.testing.assert_array_equal(env.state.t[frozen], t[frozen])
        np.testing.assert_array_equal(env.state.pos[frozen], pos[frozen])
        assert_obs_equal(result.obs, obs, frozen, frozen)
        assert not result.reward[frozen].any() and not result.terms[frozen].any()
        assert not result.terminated[frozen].any() and not result.truncated[frozen].any()
        assert all(e.env not in frozen for e in result.episodes)
        assert (env.state.t[running] == t[running] + k).all()
    env.reset()
    assert not env.done.any() and not env.state.t.any()


def test_usage_errors(paper: Profile) -> None:
    with pytest.raises(EnvUsageError):
        BatchedEnv(paper, num_envs=0)
    env = BatchedEnv(paper, num_envs=2)
    with pytest.raises(EnvUsageError, match="before reset"):
        env.step(np.zeros((2, 3, 2)))
    with pytest.raises(EnvUsageError, match="one seed per world"):
        env.reset(seeds=[1])
    env.reset()
    for bad in (np.zeros((2, 3)), np.zeros((1, 3, 2)), np.zeros((2, 4, 2)), np.zeros((2, 3, 3))):
        with pytest.raises(EnvUsageError, match="shape"):
            env.step(bad)
    for value in (np.nan, np.inf):
        actions = np.zeros((2, 3, 2))
        actions[1, 2, 0] = value
        with pytest.raises(EnvUsageError, match="world 1, UAV 2"):
            env.step(actions)
    assert not env.state.t.any(), "a refused step must not advance the worlds"


# --- scripted events (paper-2m1c-dynamic: new PoIs, a cylinder, muav_1 lost; steps read from it) --
def _event(profile: Profile, kind: str):
    return next(e for e in profile.events if e.kind == kind)


@pytest.fixture(scope="module")
def dynamic_run(dynamic: Profile) -> dict:
    """Two worlds of the dynamic profile flown to the step limit; every UAV hovers, except that
    muav_1 is told to fly from the step it is lost on (it must not)."""
    env = BatchedEnv(dynamic, num_envs=2, seed=0, auto_reset=False)
    first = env.reset(seeds=[2, 3])
    s = env.state
    hist: dict[str, list] = {"poi_on": [], "cyl_on": [], "alive": [], "pos": [], "obs": [], "episodes": []}
    actions = np.zeros((2, env.n_uav, 2))
    lost_at = _event(dynamic, "uav_lost").step
    for step in range(1, dynamic.world.max_steps + 1):
        if step >= lost_at:
            actions[:, 1] = (1.0, 0.0)
        result = env.step(actions)
        hist["poi_on"].append(s.poi_on.sum(1))
        hist["cyl_on"].append(s.cyl_on.copy())
        hist["alive"].append(s.alive.copy())
        hist["pos"].append(s.pos.copy())
        hist["obs"].append(result.obs)
        hist["episodes"] += result.episodes
    hist = {k: (v if k in ("obs", "episodes") else np.array(v)) for k, v in hist.items()}
    hist.update(env=env, first=first)
    return hist


def after(step: int) -> int:
    """Index into the run's history of the state just after ``step`` (steps count from 1)."""
    return step - 1


def test_events_run_survives_to_the_time_limit(dynamic_run: dict) -> None:
    assert [(e.length, e.cause) for e in dynamic_run["episodes"]] == [(700, "time limit")] * 2


def test_new_pois_appear_at_their_step_and_count_in_C(dynamic_run: dict, dynamic: Profile) -> None:
    event = _event(dynamic, "new_pois")
    at, count = event.step, event.count
    x0, y0, x1, y1 = event.region or (0.0, 0.0, *dynamic.world.size[:2])
    on = dynamic_run["poi_on"]
    assert (on[: after(at)] == 100).all()
    assert (on[after(at):] == 100 + count).all()
    s = dynamic_run["env"].state
    new = s.poi_appear == at
    assert new.sum(1).tolist() == [count, count]
    assert (s.poi_pos[new][:, 0] >= x0).all() and (s.poi_pos[new][:, 0] <= x1).all()
    assert (s.poi_pos[new][:, 1] >= y0).all() and (s.poi_pos[new][:, 1] <= y1).all()
    for b, e in enumerate(dynamic_run["episodes"]):
        collected = s.collected[b].sum()
        assert collected > 0.0
        np.testing.assert_allclose(collected, (s.poi_data0[b] - s.poi_data[b]).sum(), rtol=1e-12)
        np.testing.assert_allclose(e.metrics["C"], collected / s.poi_data0[b].sum(), rtol=1e-12)
        assert e.metrics["C"] < collected / s.poi_data0[b][~new[b]].sum()


def test_obstacle_appears_at_its_step_clear_of_every_uav(dynamic_run: dict, dynamic: Profile) -> None:
    at = _event(dynamic, "obstacle").step
    cyl_on = dynamic_run["cyl_on"]
    base = dynamic.obstacles.cylinders.count
    assert (cyl_on[: after(at)].sum(-1) == base).all()
    assert (cyl_on[after(at):].sum(-1) == base + 1).all()
    s = dynamic_run["env"].state
    keep_off = dynamic.obstacles.clearance_from_start + dynamic.uav.radius
    for b in range(2):
        new = s.cyl[b, base]
        assert new[2] == 1.0
        at_placement = dynamic_run["pos"][after(at - 1), b]
        assert points_clearance(at_placement, new[None], np.zeros((0, 4))).min() >= keep_off


def test_obstacle_event_with_a_given_place(paper: Profile) -> None:
    event = ObstacleEvent(kind="obstacle", step=3, shape="box", size=0.5, at=(8.0, 8.0))
    env = BatchedEnv(paper.model_copy(update={"events": (event,)}), num_envs=1)
    env.reset(seeds=[0])
    base = paper.obstacles.boxes.count
    hover = np.zeros((1, env.n_uav, 2))
    env.step(hover)
    env.step(hover)
    assert env.state.box_on[0].sum() == base
    env.step(hover)
    assert env.state.box_on[0].sum() == base + 1
    np.testing.assert_array_equal(env.state.box[0, base], [8.0, 8.0, 0.5, 0.5])


def test_obstacle_event_after_the_whole_team_is_lost(paper: Profile) -> None:
    events = (UavLostEvent(kind="uav_lost", step=2, uav="muav_0"),
              ObstacleEvent(kind="obstacle", step=4, shape="cylinder", size=1.0))
    profile = paper.with_team("1m0c").model_copy(update={"events": events})
    env = BatchedEnv(profile, num_envs=1, auto_reset=False)
    env.reset(seeds=[0])
    for _ in range(5):
        result = env.step(np.zeros((1, 1, 2)))
    assert not env.state.alive.any() and not env.done.any() and not result.reward.any()
    assert env.state.cyl_on[0].sum() == paper.obstacles.cylinders.count + 1


def test_lost_uav_stops_and_leaves_the_others_observations(dynamic_run: dict, dynamic: Profile) -> None:
    lost = _event(dynamic, "uav_lost").step
    alive, pos = dynamic_run["alive"], dynamic_run["pos"]
    assert alive[: after(lost), :, 1].all() and not alive[after(lost):, :, 1].any()
    assert alive[:, :, [0, 2]].all()
    assert (pos[after(lost):, :, 1] == pos[after(lost - 1), :, 1]).all()
    env = dynamic_run["env"]
    m_nbr, c_nbr = env.specs["muav"].slice("neighbours"), env.specs["cuav"].slice("neighbours")
    present = NEIGHBOUR_FEATURES.index("present")
    team_alive = env.specs["cuav"].offset("team") + 1 * len(TEAM_FEATURES) + TEAM_FEATURES.index("alive")
    slots = dynamic.observation.neighbour_slots
    for step, in_view in ((lost - 1, 2), (lost, 1), (700, 1)):
        obs = dynamic_run["obs"][after(step)]
        muav0 = obs.muav[:, 0, m_nbr].reshape(2, slots, -1)
        cuav0 = obs.cuav[:, 0, c_nbr].reshape(2, slots, -1)
        # the team starts together and hovers: everyone alive is in view of everyone
        assert (muav0[..., present].sum(1) == in_view).all()
        assert (cuav0[..., present].sum(1) == in_view).all()
        assert (obs.cuav[:, 0, team_alive] == (in_view == 2)).all()
        assert (obs.graph_mask[:, 0, 0] == (in_view == 2)).all(), "muav_0's closest MUAV is muav_1 or none"
        if in_view == 1:
            is_cuav = NEIGHBOUR_FEATURES.index("is_cuav")
            assert (muav0[:, 0, is_cuav] == 1.0).all(), "muav_0's one neighbour left is the CUAV"


def test_training_seeds_never_collide_with_evaluation_seeds(paper: Profile) -> None:
    assert TRAINING_SEED_BASE == 2**32
    seeds = {training_episode_seed(run, k) for run in (0, 1, 7, 2**20 - 1) for k in (0, 1, 999, 2**31)}
    assert len(seeds) == 16 and min(seeds) >= 2**32
    # Run seeds outside [0, 2**20) would alias other runs' episodes: refused.
    for bad in (-1, 2**20, 2**40 + 3):
        with pytest.raises(ValueError, match="run seed"):
            training_episode_seed(bad, 0)
    with pytest.raises(EnvUsageError, match="seed"):
        BatchedEnv(paper, num_envs=1, seed=2**20)
    env = BatchedEnv(paper, num_envs=3, seed=11)
    env.reset()
    assert env.episode_seed.tolist() == [training_episode_seed(11, k) for k in range(3)]
    env.reset(seeds=[0, 2**32 - 1, 5])
    assert env.episode_seed.tolist() == [0, 2**32 - 1, 5]
    env.reset()
    assert env.episode_seed.tolist() == [training_episode_seed(11, k) for k in range(6, 9)]


def test_reward_terms_are_named_by_TERMS(paper: Profile) -> None:
    env = BatchedEnv(paper, num_envs=1)
    env.reset(seeds=[0])
    result = env.step(np.zeros((1, env.n_uav, 2)))
    assert result.terms.shape == (1, env.n_uav, len(TERMS))
    # hovering MUAVs fly no distance: no movement reward, and exactly p_idle when they collect nothing
    muav = result.terms[0, : env.n_muav]
    assert not muav[:, TERMS.index("move")].any()
    idle = result.info["collected"][0] <= 0.0
    np.testing.assert_array_equal(muav[:, TERMS.index("idle")], np.where(idle, -paper.rewards.muav.p_idle, 0.0))


def test_a_world_without_observations_steps_the_same_rules(profile):
    """observe=False (the mission world beside the simulator): the same positions, data, energy,
    endings and metrics as the observing env; no observations, rewards zero."""
    seeds = np.array([3, 11])
    full = BatchedEnv(profile, num_envs=2, seed=0, auto_reset=False)
    bare = BatchedEnv(profile, num_envs=2, seed=0, auto_reset=False, observe=False)
    assert full.reset(seeds=seeds) is not None and bare.reset(seeds=seeds) is None
    rng = np.random.default_rng(0)
    records = {id(full): [], id(bare): []}
    for _ in range(profile.world.max_steps):
        actions = rng.uniform(-1, 1, (2, profile.team.size, 2))
        a, b = full.step(actions), bare.step(actions)
        assert b.obs is None
        for key in ("pos", "poi_data", "e_rem", "e_chg", "e_con", "c_active", "alive", "visited", "t"):
            np.testing.assert_array_equal(getattr(full.state, key), getattr(bare.state, key), err_msg=key)
        np.testing.assert_array_equal(a.terminated, b.terminated)
        np.testing.assert_array_equal(a.info["charge_target"], b.info["charge_target"])
        assert (b.reward == 0).all() and (b.terms == 0).all() and (a.reward != 0).any()
        records[id(full)] += a.episodes
        records[id(bare)] += b.episodes
        if full.done.all():
            break
    assert len(records[id(full)]) == 2
    for ra, rb in zip(records[id(full)], records[id(bare)], strict=True):
        assert ra.metrics == rb.metrics and ra.cause == rb.cause


@pytest.mark.parametrize("name", ["paper-2m1c", "paper-2m1c-dynamic"])
def test_one_world_with_a_light_compile_steps_the_same_rules(name):
    """light_compile (the mission world: one world, its rules run by the kernel's Python source,
    the cheap helpers interpreted too) gives the compiled kernel's state, bit for bit, to the end."""
    profile = load_profile(name)
    envs = [BatchedEnv(profile, num_envs=1, seed=0, auto_reset=False, observe=False, light_compile=light)
            for light in (False, True)]
    for env in envs:
        env.reset(seeds=[10_007])
    rng = np.random.default_rng(1)
    for _ in range(profile.world.max_steps):
        actions = rng.uniform(-1, 1, (1, profile.team.size, 2))
        a, b = (env.step(actions) for env in envs)
        for key in ("pos", "poi_data", "poi_on", "e_rem", "e_chg", "e_con", "c_stored", "c_wasted", "c_active",
                    "alive", "visited", "hist", "n_hist", "collected", "t"):
            np.testing.assert_array_equal(getattr(envs[0].state, key), getattr(envs[1].state, key), err_msg=key)
        np.testing.assert_array_equal(a.terminated, b.terminated)
        if envs[0].done.all():
            break
    assert envs[0].done.all() and envs[1].done.all()
    assert a.episodes[0].metrics == b.episodes[0].metrics
