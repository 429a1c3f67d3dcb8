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


def test_npz_weights_round_trip_and_check_themselves(tmp_path):
    from hgam_fly.runtime.numpy_actor import load_numpy_actor, write_numpy_actor

    folder = resource_dir("policies") / "paper-2m1c-hgam"
    module = torch.jit.load(str(folder / "muav.pt")).eval()
    size = json.loads((folder / "manifest.json").read_text())["observation"]["muav"]["size"]
    path = tmp_path / "muav.npz"
    assert write_numpy_actor(module, path, size, N_NBR)
    fast = load_numpy_actor(path)
    rng = np.random.default_rng(3)
    obs = rng.uniform(0, 1, (50, size)).astype(np.float32)
    nbr = rng.uniform(-1, 1, (50, 2, N_NBR)).astype(np.float32)
    mask = rng.random((50, 2)) < 0.5
    with torch.no_grad():
        ref = module(torch.from_numpy(obs), torch.from_numpy(nbr), torch.from_numpy(mask)).numpy()
    np.testing.assert_allclose(fast(obs, nbr, mask), ref, atol=5e-5)
    # weights that no longer give the recorded TorchScript outputs are not used
    with np.load(path) as data:
        items = {k: data[k] for k in data.files}
    items["weight:head.2.bias"] = items["weight:head.2.bias"] + 1e-3
    np.savez(tmp_path / "bad.npz", **items)
    assert load_numpy_actor(tmp_path / "bad.npz") is None


def test_the_agent_flies_shipped_npz_weights_without_importing_torch():
    """The agent's policy loads from the .npz (hash-checked, self-checked) in a process where
    importing torch fails."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'torch' or name.startswith('torch.'):\n"
        "            raise ImportError('torch is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import numpy as np\n"
        "from hgam_fly.agent.policy import load_agent_policy\n"
        "from hgam_fly.profile import load_profile\n"
        "p = load_profile('paper-2m1c')\n"
        "for i in range(3):\n"
        "    pol = load_agent_policy('hgam', p, i)\n"
        "    size = pol._obs.shape[1]\n"
        "    a = pol.act(np.zeros(size, np.float32), np.zeros((2, 9), np.float32), np.zeros(2, bool))\n"
        "    assert a.shape == (2,) and np.isfinite(a).all(), a\n"
        "    print(pol.runs_on)\n"
        "assert 'torch' not in sys.modules\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["numba", "(npz)"] * 3


def test_a_changed_npz_is_refused_by_its_hash(tmp_path):
    import shutil

    from hgam_fly.agent.policy import ExportedActorPolicy
    from hgam_fly.errors import PolicyError
    from hgam_fly.profile import load_profile

    folder = tmp_path / "hgam"
    shutil.copytree(resource_dir("policies") / "paper-2m1c-hgam", folder)
    with open(folder / "cuav.npz", "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(PolicyError, match=r"cuav\.npz: sha256"):
        ExportedActorPolicy(folder, load_profile("paper-2m1c"), index=2)


def _large_set_actor(seed: int, scale: float = 0.5):
    """A set-layout CUAV actor with weights ~N(0, scale): activations large enough that float32
    rounding shows (trained actors get there too)."""
    from hgam_fly.learning.set_networks import SetActor

    torch.manual_seed(seed)
    actor = SetActor(87, 12, role=1, hidden=64)
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, scale)
    return torch.jit.script(actor).eval()


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_a_numpy_forward_is_held_to_torchs_own_rounding(tmp_path, seed):
    from hgam_fly.runtime.numpy_actor import MAX_TOLERANCE, PARITY_TOLERANCE, load_numpy_actor, write_numpy_actor

    module = _large_set_actor(seed)
    path = tmp_path / "cuav.npz"
    assert write_numpy_actor(module, path, 87, 12, slots=8)
    with np.load(path) as data:
        tol = float(data["check_tol"])
        obs, nbr, mask, ref = data["check_obs"], data["check_nbr"], data["check_mask"], data["check_out"]
    with torch.no_grad():
        own = module(torch.from_numpy(obs), torch.from_numpy(nbr), torch.from_numpy(mask)).numpy()
    torch_error = float(np.abs(own - ref).max())
    assert tol == pytest.approx(min(max(PARITY_TOLERANCE, 2 * torch_error), MAX_TOLERANCE))
    fast = load_numpy_actor(path)
    assert fast is not None
    assert np.abs(fast(obs, nbr, mask) - ref).max() <= tol


def test_a_recorded_tolerance_past_the_cap_is_refused(tmp_path):
    from hgam_fly.runtime.numpy_actor import load_numpy_actor, write_numpy_actor

    path = tmp_path / "cuav.npz"
    assert write_numpy_actor(_large_set_actor(0), path, 87, 12, slots=8)
    with np.load(path) as data:
        items = {k: data[k] for k in data.files}
    items["check_tol"] = np.float64(1.0)
    np.savez(tmp_path / "loose.npz", **items)
    assert load_numpy_actor(tmp_path / "loose.npz") is None
