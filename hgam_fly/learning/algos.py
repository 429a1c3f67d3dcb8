"""The learners by name: HGAM and MADDPG (:mod:`hgam_fly.learning.ddpg`), MAAC (:mod:`hgam_fly.learning.maac`).

    agent = make_learner("maac", {"muav": 148, "cuav": 117}, n_muav=2, n_cuav=1)

Every learner has ``act(bundle, target=False) -> (K, U, 2)``, ``update(batch, weights) -> logs``,
``soft_update()``, ``roles`` and the lists ``actors``, ``critics``, ``target_critics``,
``actor_opt``, ``critic_opt``. They differ in how they explore: the DDPG learners act
deterministically and the trainer adds Gaussian noise; MAAC samples from its policies
(``explore(bundle)``), see :func:`explores_by_sampling`.
"""

from __future__ import annotations

from hgam_fly.learning.ddpg import DdpgSettings, MultiAgentDdpg
from hgam_fly.learning.maac import Maac, MaacSettings

ALGOS = ("hgam", "maddpg", "maac")


def make_learner(algo: str, sizes: dict[str, int], n_muav: int, n_cuav: int,
                 ddpg_settings: DdpgSettings | None = None,
                 maac_settings: MaacSettings | None = None) -> MultiAgentDdpg | Maac:
    """The learner for ``algo`` (one of :data:`ALGOS`); each uses its own settings (defaults when None)."""
    if algo in ("hgam", "maddpg"):
        settings = ddpg_settings if ddpg_settings is not None else DdpgSettings()
        return MultiAgentDdpg(algo, sizes, n_muav, n_cuav, settings)
    if algo == "maac":
        return Maac(algo, sizes, n_muav, n_cuav, maac_settings)
    raise ValueError(f"unknown algorithm {algo!r}; expected one of {', '.join(ALGOS)}.")


def explores_by_sampling(agent) -> bool:
    """True when the learner explores by sampling its own policy (call ``agent.explore(bundle)``,
    add no noise); False when the trainer adds Gaussian noise to ``agent.act(bundle)``."""
    return callable(getattr(agent, "explore", None))


__all__ = ["ALGOS", "explores_by_sampling", "make_learner"]
