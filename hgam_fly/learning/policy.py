"""A trained team (from a run folder's checkpoint) as a :class:`hgam_fly.baselines.base.Policy`.

Used by ``hgam-fly eval --policy runs/x`` before a run is exported; exported TorchScript actors
are run by :mod:`hgam_fly.runtime` instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hgam_fly.baselines.shield import STAGES, Shield
from hgam_fly.errors import PolicyError
from hgam_fly.learning.algos import make_learner
from hgam_fly.learning.ddpg import DdpgSettings
from hgam_fly.learning.maac import MaacSettings
from hgam_fly.learning.replay import OBS_KEYS, obs_bundle
from hgam_fly.world.observation import learner_sizes


class CheckpointPolicy:
    """Deterministic actions (no exploration noise) of a training checkpoint's actors, behind the
    action shield the run trained with: ``shield="flight"`` adds the stages an export flies with
    (:mod:`hgam_fly.baselines.shield`), ``"steering"`` keeps the steering alone."""

    def __init__(self, path: str | Path, profile, shield: str = "flight"):
        if shield not in STAGES:
            raise PolicyError(f"--shield {shield!r}: expected one of {', '.join(STAGES)}.")
        path = Path(path)
        ckpt = path / "checkpoint.pt" if path.is_dir() else path
        if not ckpt.is_file():
            raise PolicyError(f"{ckpt}: no checkpoint here; pass a run folder written by `hgam-fly train`.")
        state = torch.load(ckpt, weights_only=False, map_location="cpu")
        cfg = state["config"]
        self.agent = make_learner(cfg["algo"], learner_sizes(profile), profile.team.muavs, profile.team.cuavs,
                                  DdpgSettings(**cfg["ddpg"]), MaacSettings(**cfg.get("maac", {})),
                                  layout=profile.observation.layout)
        try:
            self.agent.load_state_dict(state["agent"])
        except RuntimeError as err:
            raise PolicyError(
                f"{ckpt}: the checkpoint was trained for profile {cfg['profile']!r} (team {cfg.get('team')}, "
                f"view {cfg.get('view')}) and does not fit profile {profile.name!r} ({profile.team}): {err}"
            ) from None
        self.agent.eval()
        self.shield = Shield.from_profile(profile, flight=shield == "flight") if cfg.get("shield", False) else None
        self.name = f"{cfg['algo']}@{path.name}"

    def reset(self, env, envs: np.ndarray) -> None:
        pass

    def act(self, env, obs) -> np.ndarray:
        bundle = {k: torch.from_numpy(v) for k, v in zip(OBS_KEYS, obs_bundle(obs), strict=True)}
        with torch.no_grad():
            actions = self.agent.act(bundle).numpy().astype(np.float64)
        return actions if self.shield is None else self.shield.team(obs, actions)
