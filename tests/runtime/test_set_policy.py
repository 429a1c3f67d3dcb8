"""One exported set-layout actor file flies any team up to its manifest's maximum."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import PolicyError
from hgam_fly.learning.config import TrainConfig
from hgam_fly.learning.export import export_actors
from hgam_fly.learning.train import Trainer
from hgam_fly.profile import load_profile
from hgam_fly.registry import make_policy, policy_profile
from hgam_fly.runtime.actors import load_actors
from hgam_fly.runtime.numpy_actor import load_numpy_actor


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    tr = Trainer(TrainConfig(family="generalist", budget=1000, buffer=500, num_envs=2, out=str(run)))
    tr.save()
    out = tmp_path_factory.mktemp("actors")
    manifest = export_actors(run, out, parity_samples=200, max_uavs=9)
    return out, manifest


def test_the_manifest_records_the_layout_and_the_largest_team(exported):
    _, manifest = exported
    assert (manifest["layout"], manifest["max_uavs"], manifest["family"]) == ("set", 9, "generalist")
    assert set(manifest["files"]) == {"muav.pt", "cuav.pt", "muav.npz", "cuav.npz"}


@pytest.mark.parametrize("team", ["1m1c", "2m1c", "3m1c", "4m2c", "6m3c"])
def test_one_actor_file_flies_every_team(exported, team):
    folder, _ = exported
    profile = load_profile("paper-2m1c", team=team)
    own = policy_profile(str(folder), profile)
    assert own.observation.layout == "set" and own.team == profile.team
    policy = make_policy(str(folder), own)
    env = BatchedEnv(own, num_envs=3, seed=0, auto_reset=False)
    obs = env.reset(seeds=[10_000, 10_001, 10_002])
    actions = policy.act(env, obs)
    assert actions.shape == (3, own.team.size, 2) and np.isfinite(actions).all()
    assert np.abs(actions).max() <= 1.0
    # what sits behind the mask does not matter
    junk = obs.graph.copy()
    junk[~obs.graph_mask] = 7.0
    obs.graph = junk
    np.testing.assert_allclose(policy.act(env, obs), actions, atol=1e-6)


def test_the_agents_numba_forward_matches_torch_on_a_big_team(exported):
    import torch

    folder, _ = exported
    profile = load_profile("paper-2m1c", team="6m3c", layout="set")
    actors = load_actors(folder, profile).actors
    fast = load_numpy_actor(folder / "cuav.npz")
    assert fast is not None
    env = BatchedEnv(profile, num_envs=2, seed=0, auto_reset=False)
    obs = env.reset(seeds=[10_000, 10_001])
    o, g, k = obs.cuav.reshape(6, -1), obs.graph[:, 6:].reshape(6, 8, -1), obs.graph_mask[:, 6:].reshape(6, 8)
    with torch.no_grad():
        ref = actors["cuav"](torch.from_numpy(o), torch.from_numpy(g), torch.from_numpy(k)).numpy()
    np.testing.assert_allclose(fast(o, g, k), ref, atol=1e-5)


def test_a_team_over_the_maximum_is_refused(exported):
    folder, _ = exported
    big = load_profile("paper-2m1c", team="8m2c", layout="set")
    with pytest.raises(PolicyError, match="10 UAVs, more than the 9"):
        make_policy(str(folder), big)


def test_a_slots_profile_is_refused_with_the_fix(exported):
    folder, _ = exported
    with pytest.raises(PolicyError, match="layout='set'"):
        make_policy(str(folder), load_profile("paper-2m1c"))
