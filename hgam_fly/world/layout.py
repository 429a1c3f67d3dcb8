"""Per-episode layouts: where the obstacles, PoIs and UAVs start, drawn from one episode seed.

A layout depends only on the profile and the episode seed, never on the batch an episode runs
in, so episode ``s`` is the same world whether it is evaluated alone or among 1024 others.

Seeds: evaluation and user-chosen episodes use seeds below ``2**32``; training episodes use
:func:`training_episode_seed`, which is always at or above ``2**32``, so no evaluation episode can
ever be one the policy was trained on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
from numba import njit

from hgam_fly.compiling import interpreted
from hgam_fly.errors import ProfileError
from hgam_fly.profile import NewPoisEvent, Profile
from hgam_fly.world.geometry import obstacle_distance

TRAINING_SEED_BASE = 2**32
# Validation episodes, for choosing settings and checkpoints: seeds 10000.., disjoint from the
# evaluation seeds every table uses (0..9999) and from every training episode (>= 2**32).
VALIDATION_SEED_BASE = 10_000


def training_episode_seed(run_seed: int, episode: int) -> int:
    """Seed of the ``episode``-th training episode of a run; always >= 2**32.

    Run seeds are below 2**20 and a run has fewer than 2**32 episodes, so two runs with
    different seeds never share an episode.
    """
    if not 0 <= int(run_seed) < 2**20 or not 0 <= int(episode) < 2**32:
        raise ValueError(f"run seed must be in [0, 2**20) and episode in [0, 2**32); got {run_seed}, {episode}")
    return TRAINING_SEED_BASE + int(run_seed) * 2**32 + int(episode)


def episode_rng(seed: int) -> np.random.Generator:
    """The random stream of one episode (layout, then in-episode events)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) % 2**63, 0x48474D]))


@dataclass(frozen=True)
class Layout:
    """One episode's initial world.

    cylinders: (Kc, 3) cx, cy, r;  boxes: (Kb, 4) cx, cy, hx, hy  (only the initial ones);
    poi_pos: (P_total, 2);  poi_data: (P_total,);  poi_appear: (P_total,) step at which each PoI
    appears (0 = from the start);  start: (U, 2) UAV start positions.
    """

    cylinders: np.ndarray
    boxes: np.ndarray
    poi_pos: np.ndarray
    poi_data: np.ndarray
    poi_appear: np.ndarray
    start: np.ndarray


def points_clearance(points: np.ndarray, cylinders: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distance from each point ``(n, 2)`` to the nearest listed obstacle surface, ``(n,)``;
    inf where there are no obstacles, negative inside one."""
    best = np.full(len(points), np.inf)
    if len(cylinders):
        d = np.hypot(points[:, None, 0] - cylinders[None, :, 0], points[:, None, 1] - cylinders[None, :, 1])
        best = np.minimum(best, (d - cylinders[None, :, 2]).min(axis=1))
    if len(boxes):
        q = np.abs(points[:, None, :] - boxes[None, :, :2]) - boxes[None, :, 2:]
        outside = np.hypot(np.maximum(q[..., 0], 0.0), np.maximum(q[..., 1], 0.0))
        inside = np.minimum(np.maximum(q[..., 0], q[..., 1]), 0.0)
        best = np.minimum(best, (outside + inside).min(axis=1))
    return best


def sample_layout(profile: Profile, rng: np.random.Generator, python: bool = False) -> Layout:
    """Draw one episode's layout.

    The random numbers come from ``rng`` in one block that a numba kernel consumes by rejection
    sampling; a block that runs out is replaced by a larger one drawn next from the same stream,
    so the result is still a function of the seed alone. Raises :class:`ProfileError` when the
    profile asks for more obstacles or PoIs than fit.

    ``python``: run the kernel's Python source, and its helpers' (:func:`_python_kernel`), instead
    (the same layout, bit for bit: the same operations on the same random block; ~5 ms a layout
    instead of seconds of compile on a first run). For a caller that draws one layout, such as the
    mission world of ``sim`` and ``fly``.
    """
    width, height, _ = profile.world.size
    obs, pois = profile.obstacles, profile.pois
    regions = [(0.0, 0.0, width, height, pois.count, 0)]
    for event in profile.events:
        if isinstance(event, NewPoisEvent):
            rx0, ry0, rx1, ry1 = event.region or (0.0, 0.0, width, height)
            regions.append((rx0, ry0, rx1, ry1, event.count, event.step))
    region_arr = np.array([r[:4] for r in regions], dtype=np.float64)
    counts = np.array([r[4] for r in regions], dtype=np.int64)
    steps = np.array([r[5] for r in regions], dtype=np.int64)
    n_obstacles = obs.cylinders.count + obs.boxes.count
    budget = 64 + 2 * profile.team.size + 32 * 4 * n_obstacles + 6 * int(counts.sum())
    kernel = _python_kernel() if python else _layout_kernel
    for _ in range(5):
        u = rng.random(budget)
        out = kernel(
            u, profile.team.size, np.array(profile.world.start_region, dtype=np.float64),
            obs.cylinders.count, obs.cylinders.radius[0], obs.cylinders.radius[1],
            obs.boxes.count, obs.boxes.half_size[0], obs.boxes.half_size[1],
            width, height, obs.clearance_from_start + profile.uav.radius, obs.spacing,
            region_arr, counts, pois.clearance, pois.data[0], pois.data[1],
        )
        if out is not None:
            start, cylinders, boxes, poi_pos, poi_data = out
            poi_appear = np.repeat(steps, counts)
            return Layout(cylinders, boxes, poi_pos, poi_data, poi_appear, start)
        budget *= 8
    raise ProfileError(
        f"Profile {profile.name!r}: could not place the obstacles and PoIs in the workspace; "
        "lower obstacles.*.count, obstacles.spacing, obstacles.clearance_from_start or "
        "pois.clearance."
    )


@cache
def _python_kernel() -> Callable:
    """The layout kernel's Python source calling its helpers' Python source too, so that drawing
    one layout compiles neither the kernel nor its helpers."""
    return interpreted(_layout_kernel)


@njit(cache=True)
def _bounding_gap(ax, ay, ar, cyl, n_cyl, box, n_box):
    """Gap between a bounding circle and the bounding circles of the placed obstacles."""
    best = np.inf
    for j in range(n_cyl):
        best = min(best, np.hypot(ax - cyl[j, 0], ay - cyl[j, 1]) - ar - cyl[j, 2])
    for j in range(n_box):
        best = min(best, np.hypot(ax - box[j, 0], ay - box[j, 1]) - ar - np.hypot(box[j, 2], box[j, 3]))
    return best


@njit(cache=True)
def _layout_kernel(u, team, start_region, n_cyl, r_lo, r_hi, n_box, h_lo, h_hi, width, height,
                   keep_off, spacing, regions, counts, poi_clearance, data_lo, data_hi):
    """Rejection-sample one layout from the uniforms ``u``; None when they run out."""
    n = u.shape[0]
    k = 0
    start = np.empty((team, 2))
    for j in range(team):
        start[j, 0] = start_region[0] + (start_region[2] - start_region[0]) * u[k]
        start[j, 1] = start_region[1] + (start_region[3] - start_region[1]) * u[k + 1]
        k += 2
    cyl = np.zeros((n_cyl, 3))
    box = np.zeros((n_box, 4))
    cyl_on = np.ones(n_cyl, dtype=np.bool_)
    box_on = np.ones(n_box, dtype=np.bool_)
    one_c = np.zeros((1, 3))
    one_b = np.zeros((1, 4))
    yes = np.ones(1, dtype=np.bool_)
    no = np.zeros(1, dtype=np.bool_)
    placed_c = np.int64(0)      # not the literal 0, which compiles _bounding_gap a second time
    placed_b = np.int64(0)
    while placed_c + placed_b < n_cyl + n_box:
        if k + 4 > n:
            return None
        is_cyl = placed_c < n_cyl
        if is_cyl:
            r = r_lo + (r_hi - r_lo) * u[k]
            ex, ey, bound = r, r, r
            k += 1
        else:
            hx = h_lo + (h_hi - h_lo) * u[k]
            hy = h_lo + (h_hi - h_lo) * u[k + 1]
            ex, ey, bound = hx, hy, np.hypot(hx, hy)
            k += 2
        cx = ex + (width - 2 * ex) * u[k]
        cy = ey + (height - 2 * ey) * u[k + 1]
        k += 2
        if is_cyl:
            one_c[0, 0], one_c[0, 1], one_c[0, 2] = cx, cy, r
        else:
            one_b[0, 0], one_b[0, 1], one_b[0, 2], one_b[0, 3] = cx, cy, hx, hy
        ok = True
        for j in range(team):
            d = obstacle_distance(start[j, 0], start[j, 1], one_c, yes if is_cyl else no,
                                  one_b, no if is_cyl else yes)
            if d < keep_off:
                ok = False
                break
        # Leave corridors between obstacles: bounding circles keep `spacing` apart.
        if ok and _bounding_gap(cx, cy, bound, cyl, placed_c, box, placed_b) < spacing:
            ok = False
        if ok:
            # element by element: a row assignment compiles numba's shape-mismatch error path (~2 s)
            if is_cyl:
                for q in range(3):
                    cyl[placed_c, q] = one_c[0, q]
                placed_c += 1
            else:
                for q in range(4):
                    box[placed_b, q] = one_b[0, q]
                placed_b += 1
    total = 0
    for r in range(counts.shape[0]):
        total += counts[r]
    poi_pos = np.empty((total, 2))
    filled = 0
    for r in range(counts.shape[0]):
        x0 = max(regions[r, 0], 0.0)
        y0 = max(regions[r, 1], 0.0)
        x1 = min(regions[r, 2], width)
        y1 = min(regions[r, 3], height)
        got = 0
        while got < counts[r]:
            if k + 2 > n:
                return None
            px = x0 + (x1 - x0) * u[k]
            py = y0 + (y1 - y0) * u[k + 1]
            k += 2
            if obstacle_distance(px, py, cyl, cyl_on, box, box_on) >= poi_clearance:
                poi_pos[filled + got, 0] = px
                poi_pos[filled + got, 1] = py
                got += 1
        filled += counts[r]
    if k + total > n:
        return None
    poi_data = np.empty(total)
    for i in range(total):
        poi_data[i] = data_lo + (data_hi - data_lo) * u[k + i]
    return start, cyl, box, poi_pos, poi_data
