"""Trajectory figures in the manner of the paper's Figure 5: one panel per recorded episode.

    path = plot_traces([trace_hgam, trace_greedy], "runs/paths.png", title="paper-2m1c, seed 7")

A panel shows the workspace, the PoIs shaded by the data they still hold (dark: untouched, light:
emptied; a blue edge marks PoIs that appeared through an event), the obstacles (grey; hatched red
for those that appeared mid-episode), every UAV's path (MUAVs in purples and reds, CUAVs dashed in
yellows and oranges, as in the paper), start stars, end dots, an x where a UAV was lost, and small
markers where a CUAV stored energy in a MUAV's battery, each with a short line to that MUAV
(thinned to one every ``CHARGE_MARK_SPACING`` of the diagonal, so a CUAV that charges all the
time does not bury its path). Its title gives the policy, the episode seed and the five metrics.

Figures are drawn on an Agg canvas without pyplot, so nothing needs a display and the caller's
backend and open figures are left alone. The figure's size follows from the layout constants:
each panel is ``PANEL_WIDTH_IN`` wide, its map ``MAP_WIDTH_IN`` wide and as tall as the
workspace's aspect makes it, with ``HEADER_IN`` above for the panel title, ``FOOTER_IN`` below
for the shared legend, and ``SUPTITLE_IN`` more when a figure title is given.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle

from hgam_fly.errors import HgamFlyError
from hgam_fly.evaluation.trace import EpisodeTrace

PANEL_WIDTH_IN = 4.8
MAP_WIDTH_IN = 4.0
HEADER_IN = 0.6
FOOTER_IN = 1.2
SUPTITLE_IN = 0.35
LEGEND_ROWS = 3  # what the footer holds above the colour bar
CHARGE_MARK_SPACING = 0.035  # of the workspace diagonal, between charging markers along a path
DPI = 120

MUAV_COLOURS = ("#7b2cbf", "#d62828", "#c2185b", "#4a148c", "#e8590c", "#880e4f")
CUAV_COLOURS = ("#e6a700", "#f57c00", "#9e7c00", "#ffb74d")
POI_CMAP = "Greens"
EVENT_EDGE = "#1565c0"
OBSTACLE_FILL, OBSTACLE_EDGE = "#9e9e9e", "#424242"
NEW_OBSTACLE_FILL, NEW_OBSTACLE_EDGE = "#ffcdd2", "#b71c1c"
METRIC_LABELS = (("C", "C"), ("omega", "ω"), ("upsilon", "υ"), ("D", "D"), ("F", "F"))


def figure_size_in(traces: list[EpisodeTrace], title: str | None = None) -> tuple[float, float]:
    """(width, height) in inches of the figure :func:`plot_traces` draws for these traces."""
    aspect = max(t.size[1] / t.size[0] for t in traces)
    height = MAP_WIDTH_IN * aspect + HEADER_IN + FOOTER_IN + (SUPTITLE_IN if title else 0.0)
    return PANEL_WIDTH_IN * len(traces), height


def plot_traces(traces: list[EpisodeTrace], path: str | Path, title: str | None = None) -> Path:
    """Draw one panel per trace, side by side, and save them as one PNG at ``path``.

    Returns the path written. Raises :class:`HgamFlyError` when ``traces`` is empty.
    """
    traces = list(traces)
    if not traces:
        raise HgamFlyError("plot_traces needs at least one EpisodeTrace; record one with TraceRecorder first.")
    path = Path(path)
    width_in, height_in = figure_size_in(traces, title)
    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    top_in = HEADER_IN + (SUPTITLE_IN if title else 0.0)
    for k, trace in enumerate(traces):
        w, h = trace.size
        map_h_in = MAP_WIDTH_IN * h / w
        left_in = k * PANEL_WIDTH_IN + (PANEL_WIDTH_IN - MAP_WIDTH_IN) * 0.6
        bottom_in = height_in - top_in - map_h_in
        ax = fig.add_axes((left_in / width_in, bottom_in / height_in,
                           MAP_WIDTH_IN / width_in, map_h_in / height_in))
        draw_trace(ax, trace)
    if title:
        fig.text(0.5, 1.0 - 0.5 * SUPTITLE_IN / height_in, title, ha="center", va="center",
                 fontsize=12, weight="bold")
    _footer(fig, traces, width_in, height_in)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")
    return path


def draw_trace(ax: Axes, trace: EpisodeTrace) -> dict[str, list[Artist]]:
    """Draw one episode into ``ax``; returns the artists by kind (for tests and further styling).

    Kinds: ``bounds``, ``pois``, ``event_pois``, ``obstacles``, ``new_obstacles``, ``paths``,
    ``starts``, ``ends``, ``lost``, ``charging``, ``charged``.
    """
    drawn: dict[str, list[Artist]] = {k: [] for k in (
        "bounds", "pois", "event_pois", "obstacles", "new_obstacles", "paths", "starts", "ends",
        "lost", "charging", "charged")}
    w, h = trace.size
    drawn["bounds"].append(ax.add_patch(Rectangle((0, 0), w, h, fill=False, ec="black", lw=1.2, zorder=1)))
    _draw_obstacles(ax, trace, drawn)
    _draw_pois(ax, trace, drawn)
    _draw_paths(ax, trace, drawn)
    pad = 0.02 * max(w, h)
    ax.set_xlim(-pad, w + pad)
    ax.set_ylim(-pad, h + pad)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7, length=2)
    ax.set_title(panel_title(trace), fontsize=9, pad=4)
    return drawn


def panel_title(trace: EpisodeTrace) -> str:
    """'policy · seed N · cause' over 'C 0.93  ω 0.93  υ 0.30  D 0.61  F 0.97'."""
    head = f"{trace.policy} · seed {trace.seed}"
    if trace.cause:
        head += f" · ended: {trace.cause} at step {len(trace.pos) - 1}"
    values = []
    for key, label in METRIC_LABELS:
        v = trace.metrics.get(key)
        values.append(f"{label} {v:.3f}" if v is not None and np.isfinite(v) else f"{label} –")
    return head + "\n" + "   ".join(values)


def uav_colours(roles: tuple[str, ...]) -> list[str]:
    """One colour per UAV: MUAVs from the purple/red family, CUAVs from the yellow/orange one."""
    colours, m, c = [], 0, 0
    for role in roles:
        if role == "cuav":
            colours.append(CUAV_COLOURS[c % len(CUAV_COLOURS)])
            c += 1
        else:
            colours.append(MUAV_COLOURS[m % len(MUAV_COLOURS)])
            m += 1
    return colours


def event_pois(trace: EpisodeTrace) -> np.ndarray:
    """(P,) bool: PoIs that appeared through a ``new_pois`` event rather than at the start.

    A trace that carries ``poi_appear`` (step of appearance) or ``poi_on_t0`` (on at the start)
    answers directly. Otherwise the trace's profile is looked up: the layout puts event PoIs after
    the profile's ``pois.count`` initial ones. A profile that cannot be found marks none.
    """
    n = len(trace.poi_pos)
    appear = getattr(trace, "poi_appear", None)
    if appear is not None:
        return np.asarray(appear).reshape(n) > 0
    on_t0 = getattr(trace, "poi_on_t0", None)
    if on_t0 is not None:
        return np.asarray(trace.poi_on, bool) & ~np.asarray(on_t0, bool).reshape(n)
    mask = np.zeros(n, bool)
    try:
        from hgam_fly.profile import load_profile

        profile = load_profile(trace.profile)
    except (HgamFlyError, OSError):  # ResourceNotFoundError, ProfileError included
        return mask
    if n == profile.pois.count + profile.extra_pois:
        mask[profile.pois.count:] = True
    return mask


def appeared(current: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """(K,) bool: rows of ``current`` (obstacles active at the end) not among ``initial``'s rows."""
    current = np.asarray(current, dtype=np.float64)
    initial = np.asarray(initial, dtype=np.float64).reshape(-1, current.shape[1] if current.ndim == 2 else 1)
    new = np.ones(len(current), bool)
    unused = np.ones(len(initial), bool)
    for i, row in enumerate(current):
        match = np.flatnonzero(unused & np.all(np.isclose(initial, row), axis=1)) if len(initial) else []
        if len(match):
            unused[match[0]] = False
            new[i] = False
    return new


# --- drawing helpers ------------------------------------------------------------------
def _draw_obstacles(ax: Axes, trace: EpisodeTrace, drawn: dict[str, list[Artist]]) -> None:
    shapes = [(np.asarray(trace.cylinders).reshape(-1, 3), trace.cylinders_t0, "cylinder"),
              (np.asarray(trace.boxes).reshape(-1, 4), trace.boxes_t0, "box")]
    for rows, rows_t0, shape in shapes:
        for row, new in zip(rows, appeared(rows, rows_t0), strict=True):
            style = (dict(fc=NEW_OBSTACLE_FILL, ec=NEW_OBSTACLE_EDGE, hatch="////", lw=1.3) if new
                     else dict(fc=OBSTACLE_FILL, ec=OBSTACLE_EDGE, lw=0.8))
            if shape == "cylinder":
                patch = Circle((row[0], row[1]), row[2], zorder=2, **style)
            else:
                patch = Rectangle((row[0] - row[2], row[1] - row[3]), 2 * row[2], 2 * row[3], zorder=2, **style)
            drawn["new_obstacles" if new else "obstacles"].append(ax.add_patch(patch))


def _draw_pois(ax: Axes, trace: EpisodeTrace, drawn: dict[str, list[Artist]]) -> None:
    on = np.asarray(trace.poi_on, bool)
    if not on.any():
        return
    data0 = np.asarray(trace.poi_data0, np.float64)
    remaining = np.divide(trace.poi_data, data0, out=np.zeros_like(data0), where=data0 > 0)
    shade = 0.15 + 0.8 * np.clip(remaining, 0.0, 1.0)  # keep emptied PoIs visible on white
    cmap = mpl.colormaps[POI_CMAP]
    new = event_pois(trace)
    xy = np.asarray(trace.poi_pos)
    for group, sel, edge, lw in (("pois", on & ~new, "#1b5e20", 0.4), ("event_pois", on & new, EVENT_EDGE, 1.1)):
        if sel.any():
            drawn[group].append(ax.scatter(xy[sel, 0], xy[sel, 1], s=16, c=cmap(shade[sel]),
                                           edgecolors=edge, linewidths=lw, zorder=3))


def _draw_paths(ax: Axes, trace: EpisodeTrace, drawn: dict[str, list[Artist]]) -> None:
    pos = np.asarray(trace.pos)
    colours = uav_colours(trace.roles)
    lost = np.asarray(trace.lost).reshape(-1)
    for j, (role, colour) in enumerate(zip(trace.roles, colours, strict=True)):
        end = int(lost[j]) if lost[j] >= 0 else len(pos) - 1
        xy = pos[: end + 1, j]
        dashed = role == "cuav"
        # CUAVs underneath: they often fly right behind the MUAV they charge
        line, = ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.4, ls=(0, (4, 2)) if dashed else "-",
                        alpha=0.9, zorder=4 if dashed else 5)
        drawn["paths"].append(line)
        drawn["starts"].append(ax.scatter(*xy[0], marker="*", s=150, c=[colour], edgecolors="black",
                                          linewidths=0.7, zorder=7))
        if lost[j] >= 0:
            drawn["lost"].append(ax.scatter(*xy[-1], marker="X", s=90, c=[colour], edgecolors="black",
                                            linewidths=0.8, zorder=8))
        else:
            drawn["ends"].append(ax.scatter(*xy[-1], marker="o", s=36, c=[colour], edgecolors="black",
                                            linewidths=0.7, zorder=7))
    cuavs = [j for j, r in enumerate(trace.roles) if r == "cuav"]
    stored = np.asarray(trace.charge_stored).reshape(len(pos) - 1, len(cuavs))
    target = np.asarray(trace.charge_target).reshape(len(pos) - 1, len(cuavs))
    spacing = CHARGE_MARK_SPACING * float(np.hypot(*trace.size))
    for c, j in enumerate(cuavs):
        # stored at step t is the result of the move to pos[t + 1]
        steps = _thin(np.flatnonzero(stored[:, c] > 0), pos[:, j], spacing)
        if len(steps) == 0:
            continue
        at = pos[steps + 1, j]
        drawn["charging"].append(ax.scatter(at[:, 0], at[:, 1], marker="o", s=12, c=colours[j],
                                            edgecolors="black", linewidths=0.5, zorder=6))
        tgt = target[steps, c]
        ok = tgt >= 0
        if ok.any():
            muav = pos[steps[ok] + 1, tgt[ok]]
            links = np.stack([at[ok], muav], axis=1)  # (n, 2, 2) CUAV -> charged MUAV
            drawn["charged"].append(ax.add_collection(LineCollection(
                links, colors=colours[j], linewidths=0.9, alpha=0.8, zorder=6)))


def _thin(steps: np.ndarray, path: np.ndarray, spacing: float) -> np.ndarray:
    """The charging steps whose positions lie at least ``spacing`` apart along one UAV's path.

    A CUAV that charges for many steps in a row would otherwise bury its path under markers;
    the first step of every charging run is always kept.
    """
    kept: list[int] = []
    last_xy, prev = None, -2
    for t in steps:
        xy = path[t + 1]
        if t != prev + 1 or np.hypot(*(xy - last_xy)) >= spacing:
            kept.append(int(t))
            last_xy = xy
        prev = t
    return np.asarray(kept, dtype=np.int64)


def _footer(fig, traces: list[EpisodeTrace], width_in: float, height_in: float) -> None:
    roles = {r for t in traces for r in t.roles}
    handles: list[Artist] = []
    if "muav" in roles:
        handles.append(Line2D([], [], color=MUAV_COLOURS[0], lw=1.5, label="MUAV path"))
    if "cuav" in roles:
        handles.append(Line2D([], [], color=CUAV_COLOURS[0], lw=1.5, ls=(0, (4, 2)), label="CUAV path"))
    handles += [
        Line2D([], [], ls="", marker="*", ms=11, mfc="white", mec="black", label="start"),
        Line2D([], [], ls="", marker="o", ms=6, mfc="white", mec="black", label="end"),
    ]
    if any((np.asarray(t.lost) >= 0).any() for t in traces):
        handles.append(Line2D([], [], ls="", marker="X", ms=8, mfc="white", mec="black", label="lost"))
    if any((np.asarray(t.charge_stored) > 0).any() for t in traces):
        handles += [
            Line2D([], [], ls="", marker="o", ms=4, mfc=CUAV_COLOURS[0], mec="black", mew=0.5,
                   label="charging"),
            Line2D([], [], color=CUAV_COLOURS[0], lw=0.9, label="charge link"),
        ]
    handles.append(Patch(fc=OBSTACLE_FILL, ec=OBSTACLE_EDGE, label="obstacle"))
    if any(appeared(t.cylinders, t.cylinders_t0).any() or appeared(t.boxes, t.boxes_t0).any() for t in traces):
        handles.append(Patch(fc=NEW_OBSTACLE_FILL, ec=NEW_OBSTACLE_EDGE, hatch="////", label="new obstacle"))
    if any(event_pois(t).any() for t in traces):
        handles.append(Line2D([], [], ls="", marker="o", ms=5, mfc=mpl.colormaps[POI_CMAP](0.95),
                              mec=EVENT_EDGE, mew=1.1, label="new PoI"))
    # below the tick labels: legend rows, then the colour bar of the PoIs' remaining data
    ncol = max(-(-len(handles) // LEGEND_ROWS), int(width_in / 1.6))
    fig.legend(handles=handles, loc="upper center", ncol=ncol, fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, (FOOTER_IN - 0.25) / height_in), columnspacing=1.0, handletextpad=0.4,
               handlelength=1.8,
               borderaxespad=0.0)
    bar_w_in = min(2.6, width_in * 0.5)
    cax = fig.add_axes(((width_in - bar_w_in) / 2 / width_in, 0.2 / height_in, bar_w_in / width_in,
                        0.08 / height_in))
    mappable = ScalarMappable(norm=Normalize(0.0, 1.0),
                                     cmap=_truncated(mpl.colormaps[POI_CMAP], 0.15, 0.95))
    bar = fig.colorbar(mappable, cax=cax, orientation="horizontal")
    bar.ax.tick_params(labelsize=6, length=2, pad=1)
    bar.ax.set_title("PoI data remaining (fraction of initial)", fontsize=7, pad=2)


def _truncated(cmap, lo: float, hi: float) -> ListedColormap:
    return ListedColormap(cmap(np.linspace(lo, hi, 256)))


__all__ = ["appeared", "draw_trace", "event_pois", "figure_size_in", "panel_title", "plot_traces", "uav_colours"]
