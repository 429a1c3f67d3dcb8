"""What the observation-only baselines read of the team, in either observation layout.

    mates = TeamView(profile)
    cuav_offset, seen = mates.nearest_cuav(obs.muav, obs.graph[:, :m])    # (B, M, 2) units, (B, M) bool
    team = mates.cuav_team(obs.cuav, obs.graph[:, m:])                    # (B, C, K, 6) per known MUAV

The slots layout carries these in the observation vector (the neighbour slots, nearest first,
and the CUAV's team block of every MUAV in index order); the set layout in the node sets
(``obs.graph`` (B, U, S, N_NODE), nearest first). Both give the same numbers for the same world:
offsets in units, and the team block's entries (battery, charged, dx, dy, dist over the workspace
diagonal, alive), one row per MUAV the CUAV knows of (index order in the slots layout, nearest
first in the set layout; unused rows are all zero, so ``alive`` is 0).
"""

from __future__ import annotations

import numpy as np

from hgam_fly.world.observation import N_NBR, N_TEAM, NEIGHBOUR_FEATURES, NODE_FEATURES, observation_specs

_NB = {name: i for i, name in enumerate(NEIGHBOUR_FEATURES)}
_ND = {name: i for i, name in enumerate(NODE_FEATURES)}


class TeamView:
    def __init__(self, profile):
        self.specs = observation_specs(profile)
        self.node_set = profile.observation.layout == "set"
        self.m, self.c = profile.team.muavs, profile.team.cuavs
        self.view = profile.view_range
        w, h, _ = profile.world.size
        self.diag = float(np.hypot(w, h))

    def nearest_cuav(self, o: np.ndarray, graph: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Offset (B, M, 2) in units from each MUAV to the nearest CUAV in view, and whether it
        sees one (B, M); ``o`` (B, M, Dm) the MUAVs' observations, ``graph`` (B, M, S, Dn) theirs."""
        if self.node_set:
            nodes = graph                                                     # (B, M, S, N_NODE)
            is_cuav = (nodes[..., _ND["present"]] > 0.5) & (nodes[..., _ND["is_cuav"]] > 0.5)
            scale = self.diag
        else:
            nodes = o[..., self.specs["muav"].slice("neighbours")].reshape(*o.shape[:2], -1, N_NBR)
            is_cuav = (nodes[..., _NB["present"]] > 0.5) & (nodes[..., _NB["is_cuav"]] > 0.5)
            scale = self.view
        first = is_cuav.argmax(-1)                                            # nearest first
        pick = np.take_along_axis(nodes, first[..., None, None], axis=-2)[..., 0, :]
        return pick[..., :2] * scale, is_cuav.any(-1)

    def cuav_team(self, o: np.ndarray, graph: np.ndarray) -> np.ndarray:
        """(B, C, K, 6) the MUAVs each CUAV knows of, as the slots layout's team block; ``o``
        (B, C, Dc) the CUAVs' observations, ``graph`` (B, C, S, Dn) theirs."""
        if not self.node_set:
            return o[..., self.specs["cuav"].slice("team")].reshape(*o.shape[:2], self.m, N_TEAM)
        nodes = graph                                                         # (B, C, S, N_NODE)
        muav = (nodes[..., _ND["present"]] > 0.5) & (nodes[..., _ND["is_muav"]] > 0.5)
        cols = [nodes[..., _ND[k]] for k in ("battery", "charged", "dx", "dy", "dist")]
        return np.stack([*cols, np.ones_like(cols[0])], -1) * muav[..., None]


__all__ = ["TeamView"]
