"""Loading exported actors: ``muav.pt`` / ``cuav.pt`` TorchScript files and ``manifest.json``.

An exported policy folder holds one TorchScript actor per role and a manifest:

    {"format": "hgam-fly-actors/1", "algo": "hgam", "profile": "paper-2m1c",
     "profile_sha256": ..., "team": "2m1c", "view": "local",
     "observation": {"muav": ObservationSpec.to_dict(), "cuav": ...},
     "action": {"step_length": 0.13, "hover_below_norm": 0.05, "meaning": ...},
     "files": {"muav.pt": {"sha256": ...}, "cuav.pt": {...}, "muav.npz": {...}, "cuav.npz": {...}},
     "training": {...}, "torch": "2.13.0", "parity_max_abs_diff": ...}

Each actor is called as ``actor(obs (K, D) float32, nbr (K, 2, Dn) float32, mask (K, 2) bool)``
and returns headings (K, 2) in [-1, 1]. ``<role>.npz`` (optional) holds the same actor's weights
with reference outputs of the TorchScript file, for the flying agent's torch-free forward
(:mod:`hgam_fly.runtime.numpy_actor`). :func:`load_actors` refuses a folder whose files do not
match their hashes or whose observation layout, team or view differ from the profile's, naming
which.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from hgam_fly.errors import PolicyError
from hgam_fly.resources import resource_dir
from hgam_fly.world.observation import observation_specs

MANIFEST_FORMAT = "hgam-fly-actors/1"
ROLES = ("muav", "cuav")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def profile_fingerprint(profile) -> str:
    """sha256 of the profile's validated content (not of its file's comments)."""
    text = json.dumps(profile.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def check_manifest(manifest: dict, profile, where: Path) -> None:
    """Raise PolicyError naming the first field of ``manifest`` that does not fit ``profile``."""
    if manifest.get("format") != MANIFEST_FORMAT:
        raise PolicyError(f"{where}: manifest format {manifest.get('format')!r} is not {MANIFEST_FORMAT!r}.")
    layout = manifest.get("layout", "slots")
    if layout != profile.observation.layout:
        raise PolicyError(f"{where}: the actors read the {layout} observation layout, the profile "
                          f"{profile.name!r} is in the {profile.observation.layout} layout; load the profile with "
                          f"layout={layout!r} (policy_profile() does).")
    if layout == "set":
        biggest = int(manifest.get("max_uavs", 0))
        if profile.team.size > biggest:
            raise PolicyError(f"{where}: the team {profile.team} has {profile.team.size} UAVs, more than the "
                              f"{biggest} these actors were exported for (manifest max_uavs); re-export with a "
                              "larger --max-uavs.")
    elif manifest.get("team") != str(profile.team):
        raise PolicyError(f"{where}: the actors were trained for team {manifest.get('team')}, "
                          f"the profile {profile.name!r} flies {profile.team}; pass a matching --profile or --uavs.")
    if manifest.get("view") != profile.observation.view:
        raise PolicyError(f"{where}: the actors were trained with {manifest.get('view')} view, "
                          f"the profile {profile.name!r} uses {profile.observation.view} view.")
    specs = observation_specs(profile)
    for role in ROLES:
        if role == "cuav" and profile.team.cuavs == 0:
            continue
        expected = specs[role].to_dict()
        got = manifest.get("observation", {}).get(role)
        if got != expected:
            detail = _first_difference(got, expected)
            raise PolicyError(f"{where}: the {role} observation layout of the actors does not match profile "
                              f"{profile.name!r} ({detail}); re-export from a run of this profile.")
    action = manifest.get("action", {})
    for key, value in (("step_length", profile.uav.step_length), ("hover_below_norm", profile.uav.hover_below_norm),
                       ("full_step_norm", profile.uav.full_step_norm)):
        if action.get(key) != value:
            raise PolicyError(f"{where}: action.{key} is {action.get(key)} in the manifest but {value} in profile "
                              f"{profile.name!r}.")


def _first_difference(got, expected) -> str:
    if got is None:
        return "the manifest has no layout for this role"
    if got.get("size") != expected["size"]:
        return f"size {got.get('size')} vs {expected['size']}"
    for a, b in zip(got.get("fields", []), expected["fields"], strict=False):
        if a != b:
            return (f"field {a.get('name')!r} at {a.get('start')}..{a.get('stop')} vs "
                    f"{b['name']!r} at {b['start']}..{b['stop']}")
    return "the field lists differ"


class ExportedActors:
    """The TorchScript actors of one exported policy folder."""

    def __init__(self, folder: Path, manifest: dict, actors: dict):
        from hgam_fly.baselines.shield import Shield

        self.folder = folder
        self.manifest = manifest
        self.actors = actors
        shield = manifest.get("action", {}).get("shield")
        self.shield = None if shield is None else Shield.from_dict(shield)

    def act_role(self, role: str, obs: np.ndarray, nbr: np.ndarray, mask: np.ndarray,
                 link: np.ndarray | None = None) -> np.ndarray:
        """Headings (K, 2) for K UAVs of one role; inputs as in the module docstring, ``link``
        (K, 3) the team link as each knows it (``Observation.link``). Behind the actor, the action
        shield its manifest names (if any)."""
        import torch

        with torch.no_grad():
            out = self.actors[role](torch.from_numpy(np.ascontiguousarray(obs, np.float32)),
                                    torch.from_numpy(np.ascontiguousarray(nbr, np.float32)),
                                    torch.from_numpy(np.ascontiguousarray(mask, bool)))
        out = out.numpy().astype(np.float64)
        return out if self.shield is None else self.shield(np.asarray(obs, np.float64), out, role, link)


def read_manifest(folder: str | Path, profile) -> dict:
    """The manifest of an exported policy folder, checked against ``profile`` (no torch needed)."""
    folder = Path(folder)
    manifest_path = folder / "manifest.json"
    if not manifest_path.is_file():
        raise PolicyError(f"{folder}: no manifest.json here; export actors with `hgam-fly export`.")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as err:
        raise PolicyError(f"{manifest_path}: is not valid JSON ({err}).") from None
    check_manifest(manifest, profile, manifest_path)
    return manifest


def verified_file(folder: Path, manifest: dict, name: str) -> Path:
    """``folder/name`` after checking it against the manifest's sha256; PolicyError says which
    file is missing or changed."""
    path = folder / name
    entry = manifest.get("files", {}).get(name)
    if entry is None or not path.is_file():
        raise PolicyError(f"{folder}: the manifest or the folder lacks {name}.")
    digest = sha256_file(path)
    if digest != entry.get("sha256"):
        raise PolicyError(f"{path}: sha256 {digest[:12]}... does not match the manifest's "
                          f"{str(entry.get('sha256'))[:12]}...; the file was changed or damaged.")
    return path


def load_actors(folder: str | Path, profile) -> ExportedActors:
    """Load and verify an exported policy folder for ``profile``."""
    import torch

    folder = Path(folder)
    manifest = read_manifest(folder, profile)
    actors = {}
    roles = ROLES if profile.team.cuavs else ("muav",)
    for role in roles:
        path = verified_file(folder, manifest, f"{role}.pt")
        actors[role] = torch.jit.load(str(path), map_location="cpu").eval()
    return ExportedActors(folder, manifest, actors)


GENERALIST = "generalist"    # policies/generalist-<algo>/: the set-layout policy for any profile and team


def manifest_fits_team(manifest: dict, profile) -> bool:
    """Whether an exported policy's manifest can fly ``profile``'s team: the same team in the
    slots layout; up to its ``max_uavs`` in the set layout."""
    if manifest.get("layout", "slots") == "set":
        return profile.team.size <= int(manifest.get("max_uavs", 0))
    return manifest.get("team") == str(profile.team)


def shipped_policy_dir(name: str, profile) -> Path | None:
    """The shipped folder for a policy name (``hgam``) and a profile, or None.

    Layout: ``policies/<profile name>-<algo>/`` (a specialist, e.g. ``policies/paper-2m1c-hgam/``;
    a local profile switched to global view looks in ``policies/<profile name>-global-<algo>/``
    first) when it flies the profile's team; else the generalist ``policies/generalist-<algo>/``
    when its manifest takes the team and the view; else the specialist anyway (whose check then
    says what does not fit).
    """
    try:
        root = resource_dir("policies")
    except Exception:  # no shipped policies at all
        return None
    names = [f"{profile.name}-{name}"]
    if profile.observation.view == "global" and not profile.name.endswith("-global"):
        names.insert(0, f"{profile.name}-global-{name}")   # `--view global` on a local profile
    found = [root / folder for folder in names if (root / folder / "manifest.json").is_file()]
    for folder in found:
        if manifest_fits_team(json.loads((folder / "manifest.json").read_text()), profile):
            return folder
    general = root / f"{GENERALIST}-{name}"
    if (general / "manifest.json").is_file():
        manifest = json.loads((general / "manifest.json").read_text())
        if manifest_fits_team(manifest, profile) and manifest.get("view") == profile.observation.view:
            return general
    return found[0] if found else None


class ActorPolicy:
    """An exported policy folder as a batched-env Policy (decentralized: observations only)."""

    def __init__(self, folder: str | Path, profile, name: str | None = None):
        self.bundle = load_actors(folder, profile)
        self.m, self.c = profile.team.muavs, profile.team.cuavs
        self.name = name or self.bundle.manifest.get("algo", "actor")

    def reset(self, env, envs: np.ndarray) -> None:
        pass

    def act(self, env, obs) -> np.ndarray:
        b = obs.muav.shape[0]
        out = np.zeros((b, self.m + self.c, 2))
        m = self.m
        s, dn = obs.graph.shape[2], obs.graph.shape[3]
        link = obs.link
        out[:, :m] = self.bundle.act_role(
            "muav", obs.muav.reshape(b * m, -1), obs.graph[:, :m].reshape(b * m, s, dn),
            obs.graph_mask[:, :m].reshape(b * m, s),
            None if link is None else link[:, :m].reshape(b * m, 3)).reshape(b, m, 2)
        if self.c:
            c = self.c
            out[:, m:] = self.bundle.act_role(
                "cuav", obs.cuav.reshape(b * c, -1), obs.graph[:, m:].reshape(b * c, s, dn),
                obs.graph_mask[:, m:].reshape(b * c, s),
                None if link is None else link[:, m:].reshape(b * c, 3)).reshape(b, c, 2)
        return out
