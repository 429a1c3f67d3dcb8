"""The paper's five episode metrics, and their mean with a 95% interval over episodes.

- ``C``: collected data / initial data (of every PoI that appeared during the episode).
- ``omega``: Jain's index over the PoIs' *collected fractions* ``(m0 - mT) / m0``. The paper
  prints the remaining fraction ``mT / m0``, but its tables (omega close to C in every column)
  only fit the collected fraction: with the printed formula omega would be near 0 whenever C is
  near 1 (everything collected leaves an all-zero vector of remaining fractions).
- ``upsilon``: mean over MUAVs of ``Ed / (Er0 + Ec)``, energy consumed over energy available.
- ``D``: mean over CUAVs of steps spent actively charging (some energy stored) over the episode
  length; NaN for a team without CUAVs.
- ``F``: Jain's index over the MUAVs' ``Ec / Emax``.

Jain's index of an all-zero vector is 1 (see :func:`hgam_fly.world.rules.jain`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hgam_fly.world.rules import jain

METRICS = ("C", "omega", "upsilon", "D", "F")


def jain_index(values: np.ndarray) -> float:
    """Jain's fairness index ``(sum x)^2 / (n sum x^2)``; 1.0 for an all-zero or empty vector."""
    values = np.asarray(values, dtype=np.float64)
    return float(jain(values, np.ones(values.shape, dtype=bool)))


def episode_metrics(
    poi_data0: np.ndarray,
    poi_data: np.ndarray,
    poi_on: np.ndarray,
    e_init: np.ndarray,
    e_con: np.ndarray,
    e_chg: np.ndarray,
    c_active: np.ndarray,
    length: int,
    battery_max: float,
) -> dict[str, float]:
    """The five metrics of one finished episode.

    poi_data0 / poi_data / poi_on (P,): initial and remaining data, appeared mask;
    e_init / e_con / e_chg (M,): MUAV energy at start, consumed, charged;
    c_active (C,): steps each CUAV spent actively charging; length: steps in the episode.
    """
    batch = batch_episode_metrics(poi_data0[None], poi_data[None], poi_on[None], e_init[None], e_con[None],
                                  e_chg[None], c_active[None], np.array([length]), battery_max)
    return {k: float(v[0]) for k, v in batch.items()}


def _jain_rows(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Jain's index of each row of ``x`` (K, N) over ``mask``; 1.0 for all-zero or empty rows."""
    x = np.where(mask, x, 0.0)
    s, s2, n = x.sum(1), (x * x).sum(1), mask.sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = s * s / (n * s2)
    return np.where((n == 0) | (s2 <= 0), 1.0, value)


def batch_episode_metrics(poi_data0, poi_data, poi_on, e_init, e_con, e_chg, c_active, length,
                          battery_max: float) -> dict[str, np.ndarray]:
    """The five metrics of K finished episodes at once; the arrays of :func:`episode_metrics`
    with a leading episode axis, ``length`` (K,). Returns (K,) arrays."""
    on = poi_on & (poi_data0 > 0)
    initial = np.where(on, poi_data0, 0.0).sum(1)
    got = np.where(on, poi_data0 - poi_data, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(on, got / np.where(on, poi_data0, 1.0), 0.0)
        c = np.where(initial > 0, got.sum(1) / initial, 0.0)
    length = np.maximum(np.asarray(length), 1)
    return {
        "C": c,
        "omega": _jain_rows(frac, on),
        "upsilon": (e_con / (e_init + e_chg)).mean(1),
        "D": (c_active / length[:, None]).mean(1) if c_active.shape[1] else np.full(len(length), math.nan),
        "F": _jain_rows(e_chg / battery_max, np.ones(e_chg.shape, bool)),
    }


# Two-sided 97.5% quantiles of Student's t for 1..30 degrees of freedom; 1.96 beyond.
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def mean_ci95(values: Sequence[float]) -> dict[str, float]:
    """Mean and the half-width of its 95% confidence interval (Student's t), NaNs dropped."""
    x = np.asarray([v for v in values if not math.isnan(v)], dtype=np.float64)
    if len(x) == 0:
        return {"mean": math.nan, "ci95": math.nan, "n": 0}
    if len(x) == 1:
        return {"mean": float(x[0]), "ci95": math.nan, "n": 1}
    dof = len(x) - 1
    q = _T975[dof - 1] if dof <= len(_T975) else 1.96
    return {"mean": float(x.mean()), "ci95": float(q * x.std(ddof=1) / math.sqrt(len(x))), "n": len(x)}


def summarize(episodes: Sequence[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and 95% interval of each metric over episodes."""
    return {name: mean_ci95([e[name] for e in episodes]) for name in METRICS}
