"""The numba forward of the shipped actors equals their TorchScript modules."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hgam_fly.resources import resource_dir  # noqa: E402
from hgam_fly.runtime.numpy_actor import numpy_actor  # noqa: E402
from hgam_fly.world.observation import N_NBR  # noqa: E402


@pytest.mark.parametrize("algo", ["hgam", "maddpg", "maac"])
@pytest.mark.parametrize("role", ["muav", "cuav"])
def test_fast_forward_matches_torchscript(algo, role):
    folder = resource_dir("policies") / f"paper-2m1c-{algo}"
    module = torch.jit.load(str(folder / f"{role}.pt")).eval()
    size = json.loads((folder / "manifest.json").read_text())["observation"][role]["size"]
    fast = numpy_actor(module, size, N_NBR)
    assert fast is not None
    rng = np.random.default_rng(42)                 # other inputs than the self-check's
    obs = rng.uniform(-0.5, 1.5, (200, size)).astype(np.float32)
    nbr = rng.uniform(-1, 1, (200, 2, N_NBR)).astype(np.float32)
    mask = rng.random((200, 2)) < 0.4
    mask[:5] = False                               # nothing in view: attention over the UAV alone
    with torch.no_grad():
        ref = module(torch.from_numpy(obs), torch.from_numpy(nbr), torch.from_numpy(mask)).numpy()
    np.testing.assert_allclose(fast(obs, nbr, mask), ref, atol=1e-5)


def test_an_unknown_architecture_falls_back_to_torch():
    class Other(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.layer = torch.nn.Linear(4, 2)

        def forward(self, obs, nbr, mask):
            return torch.tanh(self.layer(obs))

    assert numpy_actor(torch.jit.script(Other()), 4, N_NBR) is None
