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
from hgam_fly.learning.graph_ddpg import GraphDdpg
from hgam_fly.learning.maac import Maac, MaacSettings

ALGOS = ("hgam", "maddpg", "maac")


def make_learner(algo: str, sizes: dict[str, int], n_muav: int, n_cuav: int,
                 ddpg_settings: DdpgSettings | None = None,
                 maac_settings: MaacSettings | None = None,
                 layout: str = "slots") -> MultiAgentDdpg | GraphDdpg | Maac:
    """The learner for ``algo`` (one of :data:`ALGOS`) on the observation ``layout``; each uses
    its own settings (defaults when None). On the set layout HGAM's actors reduce their node set
    as ``ddpg.set_encoder`` says (attention, the paper's; mean; none) and MADDPG's take the
    padded set flat; both share :class:`~hgam_fly.learning.graph_ddpg.GraphDdpg`'s graph critic."""
    if algo in ("hgam", "maddpg"):
        settings = ddpg_settings if ddpg_settings is not None else DdpgSettings()
        if layout == "set":
            return GraphDdpg(algo, sizes, n_muav, n_cuav, settings,
                             neighbours="flat" if algo == "maddpg" else settings.set_encoder)
        return MultiAgentDdpg(algo, sizes, n_muav, n_cuav, settings)
    if layout == "set":
        raise ValueError("MAAC trains on the slots observation layout only; use --algo hgam or maddpg "
                         "for a set-layout profile or family.")
    if algo == "maac":
        return Maac(algo, sizes, n_muav, n_cuav, maac_settings)
    raise ValueError(f"unknown algorithm {algo!r}; expected one of {', '.join(ALGOS)}.")


def explores_by_sampling(agent) -> bool:
    """True when the learner explores by sampling its own policy (call ``agent.explore(bundle)``,
    add no noise); False when the trainer adds Gaussian noise to ``agent.act(bundle)``."""
    return callable(getattr(agent, "explore", None))


__all__ = ["ALGOS", "explores_by_sampling", "make_learner"]
