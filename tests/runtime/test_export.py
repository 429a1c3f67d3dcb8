"""Export: TorchScript parity, a torch-only load, and manifests that refuse a mismatch."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hgam_fly.errors import PolicyError  # noqa: E402
from hgam_fly.learning.config import TrainConfig  # noqa: E402
from hgam_fly.learning.export import export_actors  # noqa: E402
from hgam_fly.learning.train import train  # noqa: E402
from hgam_fly.profile import load_profile  # noqa: E402
from hgam_fly.registry import make_policy  # noqa: E402
from hgam_fly.runtime.actors import load_actors  # noqa: E402


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    cfg = TrainConfig(profile="paper-2m1c", algo="hgam", seed=1, budget=8 * 40, out=str(root / "run"), num_envs=8,
                      start_episodes=0, batch=16, buffer=1000, checkpoint_every_s=1e9, log_every_s=1e9)
    train(cfg)
    manifest = export_actors(root / "run", root / "actors", parity_samples=2000)
    return root, manifest


def test_export_writes_scripted_actors_that_match_the_eager_ones(exported):
    _, manifest = exported
    # (.npz: the same actors' weights for the agent's torch-free forward)
    assert set(manifest["files"]) == {"muav.pt", "cuav.pt", "muav.npz", "cuav.npz"}
    assert manifest["parity_max_abs_diff"] <= 1e-5
    assert manifest["parity_samples"] >= 4000          # 2000 per role
    assert manifest["team"] == "2m1c" and manifest["view"] == "local"


def test_exported_policy_evaluates_like_a_policy(exported):
    root, _ = exported
    from hgam_fly.evaluation.runner import evaluate

    p = load_profile("paper-2m1c")
    result = evaluate(p, make_policy(str(root / "actors"), p), episodes=2, seed=0, trace_first=False)
    assert len(result.episodes) == 2


def test_actor_loads_and_runs_with_torch_alone(exported):
    root, _ = exported
    # A fresh interpreter in which importing hgam_fly (the training code included) is impossible.
    code = f"""
import sys, json
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "hgam_fly" or name.startswith("hgam_fly."):
            raise ImportError("no hgam_fly on this companion computer")
sys.meta_path.insert(0, Block())
import torch
m = json.load(open({str(root / "actors" / "manifest.json")!r}))
actor = torch.jit.load({str(root / "actors" / "muav.pt")!r})
d = m["observation"]["muav"]["size"]
out = actor(torch.zeros(3, d), torch.zeros(3, 2, 9), torch.zeros(3, 2, dtype=torch.bool))
assert out.shape == (3, 2) and bool((out.abs() <= 1).all())
print("ok")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith("ok")


def test_loader_refuses_another_team(exported):
    root, _ = exported
    with pytest.raises(PolicyError, match="team 2m1c"):
        load_actors(root / "actors", load_profile("paper-2m1c", team="4m2c"))


def test_loader_refuses_another_view(exported):
    root, _ = exported
    with pytest.raises(PolicyError, match="local view"):
        load_actors(root / "actors", load_profile("paper-2m1c-global"))


def test_loader_refuses_a_changed_file(exported, tmp_path):
    root, _ = exported
    import shutil

    copy = tmp_path / "actors"
    shutil.copytree(root / "actors", copy)
    with open(copy / "cuav.pt", "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(PolicyError, match=r"cuav\.pt: sha256"):
        load_actors(copy, load_profile("paper-2m1c"))


def test_loader_refuses_another_observation_layout(exported, tmp_path):
    root, _ = exported
    import shutil

    copy = tmp_path / "actors"
    shutil.copytree(root / "actors", copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["observation"]["muav"]["fields"][0]["stop"] += 1
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(PolicyError, match="muav observation layout"):
        load_actors(copy, load_profile("paper-2m1c"))
    assert np.isfinite(manifest["parity_max_abs_diff"])


@pytest.mark.parametrize("algo", ["maddpg", "maac"])
def test_every_learned_baseline_exports_and_carries_the_shield(tmp_path, algo):
    cfg = TrainConfig(profile="paper-2m1c", algo=algo, seed=2, budget=8 * 20, out=str(tmp_path / "run"), num_envs=8,
                      start_episodes=0, batch=16, buffer=1000, checkpoint_every_s=1e9, log_every_s=1e9)
    train(cfg)
    manifest = export_actors(tmp_path / "run", tmp_path / "actors", parity_samples=500)
    assert manifest["algo"] == algo and manifest["parity_max_abs_diff"] <= 1e-5
    assert manifest["action"]["shield"]["laser_beams"] == load_profile("paper-2m1c").sensors.laser_beams
    assert {"brake", "battery_hold"} <= set(manifest["action"]["shield"])       # the flight stages by default
    steering = export_actors(tmp_path / "run", tmp_path / "steering", parity_samples=200, shield="steering")
    assert not {"brake", "battery_hold"} & set(steering["action"]["shield"])
