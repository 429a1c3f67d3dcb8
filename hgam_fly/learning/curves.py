"""Training-curve figures in the manner of the paper's Figures 6-7, from run folders' ``progress.csv``.

    path = plot_training_curves(["runs/hgam-s0", "runs/hgam-s1", "runs/maddpg-s0"], "runs/curves.png")

Panels over env steps (worlds x steps collected): (a) the data collection ratio C, (b) the
episode length, (c) the reward sum of the team per episode, ``M * return_muav + C * return_cuav``
(``charts/return_*`` are means over the role's UAVs; M and C come from the run's ``config.json``),
all while exploring; and, when a run logged validations, (d) C of its deterministic actors on the
validation episodes (seeds 10000..), the figure that tells how good the policy itself is.
Each logged row is already a mean over the last 100 episodes; ``smooth`` adds an exponential
moving average over rows (TensorBoard's, bias-corrected; 0 draws the rows as logged).

Runs sharing a label are seeds of one method: they are drawn as their mean over the env-step range
all of them reached, with a band from their minimum to their maximum, and each seed as a faint
line over its own length. A run's default label is its
algorithm (with `` (global view)`` etc. when the run's view was set), so seeds group by themselves.
The legend gives each curve's seed count and the wall time it took to reach its last point.

A run that was resumed after a kill logs again from its last checkpoint; rows the resumed run
rewrote (env steps not above a later row's) are dropped, so every curve moves forward.

Figures are drawn on an Agg canvas without pyplot, as :mod:`hgam_fly.evaluation.plot` does.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

from hgam_fly.errors import HgamFlyError

FIG_SIZE_IN = (13.5, 4.4)
DPI = 120
GRID_POINTS = 300          # env-step grid on which the seeds of one label are averaged
BAND_ALPHA = 0.18
SEED_ALPHA = 0.35
# The paper's colours (HGAM blue, MADDPG green, MAAC orange); other labels take the next free ones.
ALGO_COLOURS = {"hgam": "#1f77b4", "maddpg": "#2ca02c", "maac": "#ff7f0e", "greedy": "#7f7f7f",
                "planner": "#9467bd"}
SPARE_COLOURS = ("#d62728", "#17becf", "#8c564b", "#e377c2", "#bcbd22", "#393b79", "#637939")
PANELS = (("C", "(a) data collection ratio C (exploring)", "C"),
          ("episode_length", "(b) episode length", "steps"),
          ("reward_sum", "(c) reward sum (team, per episode)", "reward"))
VALIDATION_PANEL = ("validation_C", "(d) validation C (deterministic actors)", "C")


@dataclass
class RunCurves:
    """One run's logged curves; every array is (R,) over its kept rows, in env-step order."""

    path: Path
    label: str
    algo: str
    n_muav: int
    n_cuav: int
    env_steps: np.ndarray
    wall_s: np.ndarray
    C: np.ndarray
    episode_length: np.ndarray
    reward_sum: np.ndarray
    validation_steps: np.ndarray      # (V,) env steps of the validation rows
    validation_C: np.ndarray          # (V,)

    def series(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of one panel's curve."""
        if key == "validation_C":
            return self.validation_steps, self.validation_C
        return self.env_steps, getattr(self, key)


def read_progress(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a ``progress.csv`` as float arrays (R,) (empty cells NaN), rows rewound by a
    resume dropped. Raises :class:`HgamFlyError` when the file is missing or has no usable rows."""
    path = Path(path)
    if not path.is_file():
        raise HgamFlyError(f"{path}: no progress.csv here; pass a run folder written by `hgam-fly train`.")
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        fields = list(reader.fieldnames or [])
        if "env_steps" not in fields:
            raise HgamFlyError(f"{path}: the header has no env_steps column; is this a `hgam-fly train` progress.csv?")
        kept: list[dict[str, float]] = []
        for raw in reader:
            row = {k: _float(raw.get(k)) for k in fields}
            if not math.isfinite(row["env_steps"]):
                continue
            # A resumed run logs these steps again; a validation row may share a training row's step.
            while kept and (kept[-1]["env_steps"] > row["env_steps"] or (
                    kept[-1]["env_steps"] == row["env_steps"] and _is_validation(kept[-1]) == _is_validation(row))):
                kept.pop()
            kept.append(row)
    if not kept:
        raise HgamFlyError(f"{path}: no logged rows yet; a run writes its first row after log_every_s seconds.")
    return {k: np.array([r[k] for r in kept], dtype=np.float64) for k in fields}


def load_run(run_dir: str | Path, label: str | None = None) -> RunCurves:
    """A run folder's curves, with the team size and default label from its ``config.json``."""
    run_dir = Path(run_dir)
    cols = read_progress(run_dir / "progress.csv")
    cfg = _config(run_dir)
    algo = str(cfg.get("algo", run_dir.name))
    n_muav, n_cuav = _team(cfg, run_dir)
    if label is None:
        view = cfg.get("view")
        label = algo if view in (None, "", "local") else f"{algo} ({view} view)"
    n = len(cols["env_steps"])
    nan = np.full(n, np.nan)
    val_c = cols.get("validation/C", nan)
    is_val = np.isfinite(val_c)
    train = ~is_val
    if not train.any():
        raise HgamFlyError(f"{run_dir / 'progress.csv'}: no training rows yet, only validations.")
    ret_m = cols.get("charts/return_muav", nan)[train]
    ret_c = np.nan_to_num(cols.get("charts/return_cuav", nan))[train] if n_cuav else np.zeros(int(train.sum()))
    return RunCurves(path=run_dir, label=label, algo=algo, n_muav=n_muav, n_cuav=n_cuav,
                     env_steps=cols["env_steps"][train], wall_s=cols.get("wall_s", nan)[train],
                     C=cols.get("charts/C", nan)[train],
                     episode_length=cols.get("charts/episode_length", nan)[train],
                     reward_sum=n_muav * ret_m + n_cuav * ret_c,
                     validation_steps=cols["env_steps"][is_val], validation_C=val_c[is_val])


def plot_training_curves(run_dirs: list[Path | str], path: str | Path, labels: list[str] | None = None,
                         smooth: float = 0.6, title: str | None = None) -> Path:
    """Draw C, episode length and reward sum over env steps for every run (seeds of one label
    as mean and min-max band) and save one PNG at ``path``; returns the path written."""
    run_dirs = list(run_dirs)
    if not run_dirs:
        raise HgamFlyError("plot_training_curves needs at least one run folder.")
    if labels is not None and len(labels) != len(run_dirs):
        raise HgamFlyError(f"got {len(labels)} labels for {len(run_dirs)} run folders; give one label per run or none.")
    if not 0.0 <= smooth < 1.0:
        raise HgamFlyError(f"smooth is an EMA weight in [0, 1), got {smooth}.")
    runs = [load_run(d, None if labels is None else labels[i]) for i, d in enumerate(run_dirs)]
    groups: dict[str, list[RunCurves]] = {}
    for run in runs:
        groups.setdefault(run.label, []).append(run)
    colours = _colours(groups)
    panels = PANELS + ((VALIDATION_PANEL,) if any(len(r.validation_C) for r in runs) else ())

    width = FIG_SIZE_IN[0] * len(panels) / len(PANELS)
    fig = Figure(figsize=(width, FIG_SIZE_IN[1]), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels))
    handles = []
    for label, members in groups.items():
        colour = colours[label]
        for ax, (key, _, _) in zip(axes, panels, strict=True):
            have = [r for r in members if len(r.series(key)[0])]
            if not have:
                continue
            k_smooth = 0.0 if key == "validation_C" else smooth    # validations are drawn as measured
            x, mean, lo, hi = aggregate([r.series(key) for r in have], k_smooth)
            ax.plot(x, mean, color=colour, lw=1.6, marker="o" if key == "validation_C" else None, ms=2.5)
            if len(have) > 1:
                ax.fill_between(x, lo, hi, color=colour, alpha=BAND_ALPHA, lw=0)
                for r in have:   # each seed faintly, over its whole length
                    rx, ry = r.series(key)
                    ax.plot(rx, ema(ry, k_smooth), color=colour, lw=0.6, alpha=SEED_ALPHA)
        text = legend_label(label, members)
        handles.append(Patch(fc=mpl.colors.to_rgba(colour, 0.35), ec=colour, label=text) if len(members) > 1
                       else Line2D([], [], color=colour, lw=1.6, label=text))
    for ax, (key, panel_title, ylabel) in zip(axes, panels, strict=True):
        ax.set_title(panel_title, fontsize=10)
        ax.set_xlabel("env steps (worlds x steps)", fontsize=9)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.xaxis.set_major_formatter(FuncFormatter(_si))
        ax.tick_params(labelsize=8)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.set_xlim(left=0)
        if key in ("C", "validation_C"):
            ax.set_ylim(0.0, 1.0)
        elif key == "episode_length":
            ax.set_ylim(bottom=0.0)
    if title:
        fig.suptitle(title, fontsize=11, weight="bold")
    note = f"each point: mean of the last 100 episodes; EMA {smooth:g} over log rows" if smooth else \
        "each point: mean of the last 100 episodes"
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8.5, frameon=False,
               title=note, title_fontsize=7.5)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")
    return path


def aggregate(curves: list[tuple[np.ndarray, np.ndarray]], smooth: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Seeds of one method -> (x, mean, min, max) (G,) each. One curve comes back as logged
    (smoothed); several are interpolated onto ``GRID_POINTS`` env steps over the range all reach."""
    curves = [(np.asarray(x, float), ema(y, smooth)) for x, y in curves]
    if len(curves) == 1:
        x, y = curves[0]
        return x, y, y, y
    lo_x = max(x[0] for x, _ in curves)
    hi_x = min(x[-1] for x, _ in curves)
    if hi_x <= lo_x:   # no overlap: fall back to the longest run alone
        x, y = max(curves, key=lambda c: c[0][-1])
        return x, y, y, y
    grid = np.linspace(lo_x, hi_x, GRID_POINTS)
    ys = np.stack([_interp(grid, x, y) for x, y in curves])
    with np.errstate(all="ignore"):
        return grid, np.nanmean(ys, 0), np.nanmin(ys, 0), np.nanmax(ys, 0)


def ema(y: np.ndarray, weight: float) -> np.ndarray:
    """Bias-corrected exponential moving average (TensorBoard's smoothing); NaNs are skipped."""
    y = np.asarray(y, float)
    if weight <= 0.0:
        return y.copy()
    out = np.full_like(y, np.nan)
    acc, norm = 0.0, 0.0
    for i, v in enumerate(y):
        if math.isfinite(v):
            acc = weight * acc + (1.0 - weight) * v
            norm = weight * norm + (1.0 - weight)
        if norm > 0:
            out[i] = acc / norm
    return out


def legend_label(label: str, members: list[RunCurves]) -> str:
    """'hgam · 3 seeds (mean, band min-max) · 2.0M steps in 1.9 h wall'."""
    steps = float(np.mean([r.env_steps[-1] for r in members]))
    walls = [r.wall_s[-1] for r in members if math.isfinite(r.wall_s[-1])]
    head = f"{label} · {len(members)} seeds (mean, band min-max)" if len(members) > 1 else f"{label} · 1 run"
    wall = f" in {_duration(float(np.mean(walls)))} wall" if walls else ""
    return f"{head} · {_si(steps)} steps{wall}"


# --- helpers ---------------------------------------------------------------------------
def _is_validation(row: dict[str, float]) -> bool:
    return math.isfinite(row.get("validation/C", math.nan))


def _float(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _config(run_dir: Path) -> dict:
    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        return {}
    try:
        return json.loads(cfg_path.read_text())
    except json.JSONDecodeError as err:
        raise HgamFlyError(f"{cfg_path}: not valid JSON ({err}); rewrite it or remove it.") from None


def _team(cfg: dict, run_dir: Path) -> tuple[int, int]:
    """(M, C) of the run: its ``team`` override, else its profile's team; the paper's 2m1c when the
    folder has no config.json."""
    from hgam_fly.profile import load_profile, parse_team

    if cfg.get("team"):
        team = parse_team(cfg["team"])
    elif cfg.get("profile"):
        team = load_profile(cfg["profile"]).team
    else:
        team = parse_team("2m1c")
    return team.muavs, team.cuavs


def _colours(groups: dict[str, list[RunCurves]]) -> dict[str, str]:
    out: dict[str, str] = {}
    spare = iter(SPARE_COLOURS * 4)
    taken: set[str] = set()
    for label, members in groups.items():
        colour = ALGO_COLOURS.get(label.split(" ")[0].lower()) or ALGO_COLOURS.get(members[0].algo.lower())
        if colour is None or colour in taken:
            colour = next(c for c in spare if c not in taken)
        taken.add(colour)
        out[label] = colour
    return out


def _interp(grid: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return np.full_like(grid, np.nan)
    return np.interp(grid, x[ok], y[ok])


def _si(v: float, _pos=None) -> str:
    if abs(v) >= 1e6:
        return f"{v / 1e6:.1f}M".replace(".0M", "M")
    if abs(v) >= 1e3:
        return f"{v / 1e3:.0f}k"
    return f"{v:.0f}"


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds:.0f} s"


__all__ = ["RunCurves", "aggregate", "ema", "legend_label", "load_run", "plot_training_curves", "read_progress"]
