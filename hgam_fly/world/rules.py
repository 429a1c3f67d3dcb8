"""The mission's rules for one world and one step: collection, energy, charging, dilemmas.

Each function acts on one world's arrays (no batch axis) and is a numba kernel; the batched step
in :mod:`hgam_fly.world.step` calls them world by world.

Decisions the paper leaves open, fixed here (and tested in ``tests/world/test_rules.py``):

- **Collection** (paper §3.1: "up to 0.2 data per step per PoI in range"): the cap is the PoI's,
  ``collect_rate`` per step, whoever collects. A PoI in range of several MUAVs splits what it
  gives equally between them. A MUAV collects from every PoI in range at once. "In range" is
  distance <= sensing radius.
- **Energy**: a MUAV's step demand is ``Ed = beta * c + kappa * l`` (``c`` data collected, ``l``
  distance flown). Charging arrives in the same step. The battery never goes below 0: a step that
  would drain it below 0 consumes only what was there, and the MUAV is *depleted*.
- **Charging**: each CUAV charges the closest alive MUAV within its charging radius (distance <=
  radius; ties go to the lower index) with ``e0`` per step. Energy beyond a full battery is
  wasted and counted against the CUAVs that sent it, in proportion. A CUAV is *actively
  charging* in a step when some of its energy was stored.
- **Dilemma** (paper §5.1): the sensing disks at ``t`` and ``t'`` overlap more the closer their
  centres are, so "``o(t, t') > o(t, t+1)``" is "the UAV is now closer to where it was ``k >= 2``
  steps ago than to where it was one step ago". Checked over the last ``dilemma.window`` steps,
  only while moving (hovering is not a loop).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def collect(muav_pos, muav_ok, poi_pos, poi_data, poi_ok, sensing_radius, rate, out_collected,
            in_range):
    """Collect data for one step.

    muav_pos (M, 2), muav_ok (M,) bool, poi_pos (P, 2), poi_data (P,) updated in place,
    poi_ok (P,) bool, out_collected (M,) data collected by each MUAV this step,
    in_range (M,) bool scratch.
    """
    m = muav_pos.shape[0]
    r2 = sensing_radius * sensing_radius
    out_collected[:] = 0.0
    for i in range(poi_pos.shape[0]):
        if not poi_ok[i] or poi_data[i] <= 0.0:
            continue
        n = 0
        for j in range(m):
            dx = muav_pos[j, 0] - poi_pos[i, 0]
            dy = muav_pos[j, 1] - poi_pos[i, 1]
            in_range[j] = muav_ok[j] and (dx * dx + dy * dy <= r2)
            if in_range[j]:
                n += 1
        if n == 0:
            continue
        given = min(rate, poi_data[i])
        poi_data[i] -= given
        share = given / n
        for j in range(m):
            if in_range[j]:
                out_collected[j] += share


@njit(cache=True)
def charge_targets(cuav_pos, cuav_ok, muav_pos, muav_ok, charging_radius, out_target):
    """The MUAV each CUAV charges this step (closest alive one in range), or -1."""
    r2 = charging_radius * charging_radius
    for c in range(cuav_pos.shape[0]):
        out_target[c] = -1
        if not cuav_ok[c]:
            continue
        best = math.inf
        for j in range(muav_pos.shape[0]):
            if not muav_ok[j]:
                continue
            dx = muav_pos[j, 0] - cuav_pos[c, 0]
            dy = muav_pos[j, 1] - cuav_pos[c, 1]
            d2 = dx * dx + dy * dy
            if d2 <= r2 and d2 < best:
                best = d2
                out_target[c] = j


@njit(cache=True)
def apply_energy(demand, target, e0, battery_max, e_rem, e_chg, e_con,
                 out_stored, out_wasted, out_depleted, incoming, stored_m):
    """Spend each MUAV's ``demand`` (M,) and deliver the CUAVs' charge for one step.

    target (C,) from :func:`charge_targets`; e_rem, e_chg, e_con (M,) updated in place
    (remaining, charged, consumed); out_stored / out_wasted (C,) energy each CUAV stored in a
    battery / wasted on a full one; out_depleted (M,) True where a battery reached 0.
    ``incoming`` / ``stored_m`` (M,) are scratch. The invariant
    ``remaining = initial + charged - consumed`` holds after every call.
    """
    m = e_rem.shape[0]
    incoming[:] = 0.0
    for c in range(target.shape[0]):
        out_stored[c] = 0.0
        out_wasted[c] = 0.0
        if target[c] >= 0:
            incoming[target[c]] += e0
    for j in range(m):
        after_use = e_rem[j] - demand[j]
        room = battery_max - max(after_use, 0.0)
        stored = min(incoming[j], room)
        stored_m[j] = stored
        level = after_use + stored
        if level <= 0.0:
            # The battery ran dry: consume only what there was (what remained plus what arrived).
            e_con[j] += e_rem[j] + stored
            e_rem[j] = 0.0
            out_depleted[j] = True
        else:
            e_con[j] += demand[j]
            e_rem[j] = level
            out_depleted[j] = False
        e_chg[j] += stored
    for c in range(target.shape[0]):
        j = target[c]
        if j >= 0:
            part = stored_m[j] * (e0 / incoming[j])
            out_stored[c] = part
            out_wasted[c] = e0 - part


@njit(cache=True)
def dilemma(pos, hist, n_hist):
    """True when ``pos`` (2,) is closer to a position ``k >= 2`` steps back than to the last one.

    hist (W, 2) is a ring of the last positions with the newest at index ``(n_hist - 1) % W``;
    n_hist counts the positions pushed so far.
    """
    w = hist.shape[0]
    if n_hist < 2:
        return False
    last = (n_hist - 1) % w
    step = math.hypot(pos[0] - hist[last, 0], pos[1] - hist[last, 1])
    if step <= 1e-12:
        return False
    for k in range(1, min(n_hist, w)):
        i = (n_hist - 1 - k) % w
        if math.hypot(pos[0] - hist[i, 0], pos[1] - hist[i, 1]) < step:
            return True
    return False


@njit(cache=True)
def jain(values, mask):
    """Jain's fairness index over ``values[mask]``; 1.0 for an all-zero (or empty) vector.

    1.0 is the paper's own convention: Table 3 reports F = 1.000 with D = 0.000 (no charging).
    """
    s = 0.0
    s2 = 0.0
    n = 0
    for i in range(values.shape[0]):
        if mask[i]:
            s += values[i]
            s2 += values[i] * values[i]
            n += 1
    if n == 0 or s2 <= 0.0:
        return 1.0
    return s * s / (n * s2)
