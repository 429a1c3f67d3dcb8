"""``hgam-fly export``: a training checkpoint's actors as TorchScript files plus a manifest.

    report = export_actors("runs/hgam-paper-2m1c-s0", "policies/paper-2m1c-hgam")

Writes ``muav.pt``, ``cuav.pt``, their weights for the agent's torch-free forward (``muav.npz``,
``cuav.npz``, see :mod:`hgam_fly.runtime.numpy_actor`) and ``manifest.json`` (see :mod:`hgam_fly.runtime.actors`),
then checks parity: the scripted actors reproduce the eager ones on ``parity_samples``
observations recorded from the batched env (max |eager - scripted| <= 1e-5), and the files load
back with ``torch.jit.load``. Files are written to a temporary name and moved into place.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import PolicyError
from hgam_fly.jsonio import write_json
from hgam_fly.learning.policy import CheckpointPolicy
from hgam_fly.profile import load_profile
from hgam_fly.runtime.actors import MANIFEST_FORMAT, load_actors, profile_fingerprint, read_manifest, sha256_file
from hgam_fly.runtime.numpy_actor import write_numpy_actor
from hgam_fly.world.observation import NODE_FEATURES, graph_shape, observation_specs

PARITY_TOLERANCE = 1e-5


def record_observations(profile, policy, samples: int, seed: int = 7) -> dict[str, tuple[np.ndarray, ...]]:
    """Observations the policy itself meets (with some noise so states vary), per role."""
    env = BatchedEnv(profile, num_envs=32, seed=seed)
    obs = env.reset()
    rng = np.random.default_rng(seed)
    got: dict[str, list] = {"muav": [], "cuav": []}
    m = profile.team.muavs
    per_step = env.num_envs * min(m, profile.team.cuavs or m)   # rows added per step for the scarcer role
    count = 0
    while count < samples:
        s, dn = obs.graph.shape[2], obs.graph.shape[3]
        got["muav"].append((obs.muav.reshape(-1, obs.muav.shape[-1]), obs.graph[:, :m].reshape(-1, s, dn),
                            obs.graph_mask[:, :m].reshape(-1, s)))
        if profile.team.cuavs:
            got["cuav"].append((obs.cuav.reshape(-1, obs.cuav.shape[-1]), obs.graph[:, m:].reshape(-1, s, dn),
                                obs.graph_mask[:, m:].reshape(-1, s)))
        count += per_step
        action = np.clip(policy.act(env, obs) + rng.normal(0, 0.3, (env.num_envs, env.n_uav, 2)), -1, 1)
        obs = env.step(action).obs
    return {role: tuple(np.concatenate(parts)[:samples] for parts in zip(*rows, strict=True))
            for role, rows in got.items() if rows}


# the largest team a set-layout policy is exported for unless told otherwise (6m3c and a margin):
# the manifest records it, and a team beyond it is refused
DEFAULT_MAX_UAVS = 12


def run_profile(cfg: dict, profile_name: str | None = None):
    """The profile a run trained on (a family's padded profile), or ``profile_name`` in its layout."""
    if cfg.get("family") and profile_name is None:
        from hgam_fly.family import load_family

        return load_family(cfg["family"]).padded_profile()
    return load_profile(profile_name or cfg["profile"], team=cfg.get("team"), view=cfg.get("view"),
                        layout=cfg.get("layout") or ("set" if cfg.get("family") else None))


def export_actors(checkpoint: str | Path, out: str | Path, profile_name: str | None = None,
                  parity_samples: int = 10_000, max_uavs: int = DEFAULT_MAX_UAVS, shield: str = "flight") -> dict:
    ckpt_path = Path(checkpoint)
    ckpt_file = ckpt_path / "checkpoint.pt" if ckpt_path.is_dir() else ckpt_path
    if not ckpt_file.is_file():
        raise PolicyError(f"{ckpt_file}: no checkpoint; pass a run folder written by `hgam-fly train`.")
    state = torch.load(ckpt_file, weights_only=False, map_location="cpu")
    cfg = state["config"]
    profile = run_profile(cfg, profile_name)
    in_set = profile.observation.layout == "set"
    if in_set and max_uavs < profile.team.size:
        raise PolicyError(f"--max-uavs {max_uavs} is below the {profile.team.size} UAVs the run trained with.")
    policy = CheckpointPolicy(ckpt_file, profile, shield)
    agent = policy.agent
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    roles = ["muav", "cuav"] if profile.team.cuavs else ["muav"]
    files = {}
    scripted = {}
    for r, role in enumerate(roles):
        module = torch.jit.script(agent.actors[r].eval())
        tmp = out / f".{role}.pt.tmp"
        module.save(str(tmp))
        os.replace(tmp, out / f"{role}.pt")
        files[f"{role}.pt"] = {"sha256": sha256_file(out / f"{role}.pt")}
        scripted[role] = torch.jit.load(str(out / f"{role}.pt"))
    specs = observation_specs(profile)
    files.update(write_numpy_weights(out, scripted, specs, graph_shape(profile)))

    recorded = record_observations(profile, policy, parity_samples)
    worst = 0.0
    with torch.no_grad():
        for r, role in enumerate(roles):
            obs, nbr, mask = (torch.from_numpy(a) for a in recorded[role])
            eager = agent.actors[r](obs, nbr, mask)
            script = scripted[role](obs, nbr, mask)
            worst = max(worst, float((eager - script).abs().max()))
    if worst > PARITY_TOLERANCE:
        raise PolicyError(f"{out}: scripted actors differ from the eager ones by {worst:.2e} "
                          f"(> {PARITY_TOLERANCE:.0e}); not exporting a policy that would fly differently.")
    manifest = {
        "format": MANIFEST_FORMAT,
        "algo": cfg["algo"],
        "profile": profile.name,
        "profile_sha256": profile_fingerprint(profile),
        "team": str(profile.team),
        "view": profile.observation.view,
        "layout": profile.observation.layout,
        **({"max_uavs": max_uavs, "family": cfg["family"]} if in_set and cfg.get("family") else
           {"max_uavs": max_uavs} if in_set else {}),
        "observation": {role: specs[role].to_dict() for role in roles},
        "action": {"step_length": profile.uav.step_length, "hover_below_norm": profile.uav.hover_below_norm,
                   "full_step_norm": profile.uav.full_step_norm,
                   "meaning": "heading in [-1, 1]^2; the UAV flies step_length per step along it when its norm is "
                              "at least full_step_norm, a linear fraction of it between hover_below_norm and "
                              "full_step_norm, and hovers below hover_below_norm",
                   **({"shield": policy.shield.to_dict()} if policy.shield is not None else {})},
        "inputs": ({"obs": "(K, D) float32",
                    "nbr": f"(K, S, Dn) float32: every other UAV known, nearest first, S any number up to "
                           f"max_uavs - 1, features {list(NODE_FEATURES)}",
                    "mask": "(K, S) bool: the slots in use"} if in_set else
                   {"obs": "(K, D) float32", "nbr": "(K, 2, Dn) float32: closest MUAV, closest CUAV in view",
                    "mask": "(K, 2) bool"}),
        "files": files,
        "training": {"run": str(ckpt_path), "seed": cfg["seed"], "budget": cfg["budget"],
                     "teacher": cfg.get("teacher"), **state.get("counters", {})},
        "torch": torch.__version__,
        "parity_max_abs_diff": worst,
        "parity_samples": int(sum(len(recorded[r][0]) for r in roles)),
    }
    write_json(out / "manifest.json", manifest)
    load_actors(out, profile)   # everything written loads back and verifies
    return manifest


def write_numpy_weights(out: Path, scripted: dict, specs: dict, graph: tuple[int, int]) -> dict:
    """``<role>.npz`` beside each scripted actor (when the numpy forward reproduces it; ``graph``
    the (slots, features) of its local graph); returns their manifest ``files`` entries."""
    files = {}
    slots, feats = graph
    for role, module in scripted.items():
        name = f"{role}.npz"
        if write_numpy_actor(module, out / name, specs[role].size, feats, slots=slots):
            files[name] = {"sha256": sha256_file(out / name), "of": f"{role}.pt"}
    return files


def add_numpy_weights(folder: str | Path, profile_name: str | None = None) -> dict:
    """Give a folder exported before ``.npz`` weights existed its ``<role>.npz`` files (the
    ``.pt`` files and the rest of the manifest unchanged); returns the new manifest."""
    folder = Path(folder)
    raw = json.loads((folder / "manifest.json").read_text())
    profile = load_profile(profile_name or raw["profile"], team=raw.get("team"), view=raw.get("view"),
                           layout=raw.get("layout"))
    manifest = read_manifest(folder, profile)
    actors = load_actors(folder, profile).actors
    manifest["files"].update(write_numpy_weights(folder, actors, observation_specs(profile), graph_shape(profile)))
    write_json(folder / "manifest.json", manifest)
    return manifest
