"""Stage 2 of the planner, the stops: greedy set cover of the PoIs by sensing disks."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# --- stops -------------------------------------------------------------------------------------


@njit(cache=True)
def greedy_cover(cand, gap, pois, needs, reaches):
    """Greedy set cover of ``pois`` (P, 2) by disks around ``cand`` (K, 2) whose clearance ``gap``
    (K,) allows them. Level by level (clearance ``needs[l]``, radius ``reaches[l]``) it takes the
    candidate covering the most open PoIs, the most central among equals. Returns the chosen
    candidates (S,), their levels (S,) and each PoI's stop (P,), -1 where none covers it."""
    k_n = cand.shape[0]
    p_n = pois.shape[0]
    owner = np.full(p_n, -1, np.int64)
    chosen = np.zeros(p_n, np.int64)
    level = np.zeros(p_n, np.int64)
    s_n = 0
    d = np.empty((k_n, p_n))
    for k in range(k_n):
        for i in range(p_n):
            d[k, i] = math.hypot(cand[k, 0] - pois[i, 0], cand[k, 1] - pois[i, 1])
    score = np.zeros(k_n)
    for lvl in range(needs.shape[0]):
        reach = reaches[lvl]
        usable = gap >= needs[lvl] - 1e-9
        for k in range(k_n):
            score[k] = 0.0
            if usable[k]:
                for i in range(p_n):
                    if owner[i] < 0 and d[k, i] <= reach:
                        score[k] += 1.0 - 1e-3 * d[k, i]
        while True:
            best = 0
            for k in range(1, k_n):
                if score[k] > score[best]:
                    best = k
            if score[best] < 0.5:
                break
            for i in range(p_n):
                if owner[i] < 0 and d[best, i] <= reach:
                    owner[i] = s_n
                    for k in range(k_n):
                        if usable[k] and d[k, i] <= reach:
                            score[k] -= 1.0 - 1e-3 * d[k, i]
            chosen[s_n] = best
            level[s_n] = lvl
            s_n += 1
    return chosen[:s_n], level[:s_n], owner
