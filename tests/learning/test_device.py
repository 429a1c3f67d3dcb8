"""The learner's device: names resolved, batches moved, a missing GPU refused with the fix."""

import numpy as np
import pytest
import torch

from hgam_fly.errors import TrainingError
from hgam_fly.learning.device import module_device, resolve_device, to_device


def test_cpu_and_auto_resolve():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(" CPU ") == torch.device("cpu")
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto").type == expected


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")
def test_cuda_without_a_gpu_names_the_fix():
    with pytest.raises(TrainingError, match="--device cpu"):
        resolve_device("cuda")
    with pytest.raises(TrainingError, match="no GPU"):
        resolve_device("cuda:1")


def test_unknown_device_lists_the_choices():
    with pytest.raises(TrainingError, match="auto, cpu, cuda, cuda:N"):
        resolve_device("tpu")


def test_to_device_shares_memory_on_the_cpu():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    t = to_device({"x": a}, torch.device("cpu"))["x"]
    a[0, 0] = 42.0
    assert t[0, 0].item() == 42.0


def test_module_device():
    assert module_device(torch.nn.Linear(2, 2)) == torch.device("cpu")
    assert module_device(torch.nn.Identity()) == torch.device("cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a GPU")
def test_learner_update_on_the_gpu(tmp_path):
    from hgam_fly.learning.config import TrainConfig
    from hgam_fly.learning.train import train

    cfg = TrainConfig(profile="paper-2m1c", budget=2_000, num_envs=4, start_episodes=1, out=str(tmp_path),
                      device="cuda", validate_every=10**9)
    tr = train(cfg)
    assert next(tr.agent.parameters()).is_cuda and tr.updates > 0
