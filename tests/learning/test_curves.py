"""Training-curve figures: reading progress.csv (resumed runs included), grouping seeds, the PNG."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hgam_fly.errors import HgamFlyError
from hgam_fly.learning.curves import (
    DPI,
    FIG_SIZE_IN,
    aggregate,
    ema,
    legend_label,
    load_run,
    plot_training_curves,
    read_progress,
)

FIELDS = ["env_steps", "updates", "episodes", "wall_s", "charts/C", "charts/omega", "charts/upsilon", "charts/D",
          "charts/F", "charts/episode_length", "charts/return_muav", "charts/return_cuav", "charts/noise_std",
          "losses/muav_critic_loss", "validation/C"]


def _run(tmp_path, name, rows, algo="hgam", team=None, view=None, config=True):
    d = tmp_path / name
    d.mkdir()
    if config:
        (d / "config.json").write_text(json.dumps({"profile": "paper-2m1c", "algo": algo, "team": team, "view": view}))
    with open(d / "progress.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    return d


def _row(steps, c, length=100.0, ret_m=-10.0, ret_c=20.0, wall=None):
    return {"env_steps": steps, "wall_s": steps / 100 if wall is None else wall, "charts/C": c,
            "charts/episode_length": length, "charts/return_muav": ret_m, "charts/return_cuav": ret_c,
            "losses/muav_critic_loss": ""}


def test_a_resumed_run_keeps_the_rewritten_rows_only(tmp_path):
    # killed after step 30, resumed from the checkpoint at step 10: steps 20 and 30 are logged again
    rows = [_row(10, 0.1), _row(20, 0.2), _row(30, 0.3), _row(20, 0.25), _row(30, 0.35), _row(40, 0.4)]
    cols = read_progress(_run(tmp_path, "r", rows) / "progress.csv")
    assert cols["env_steps"].tolist() == [10, 20, 30, 40]
    assert cols["charts/C"].tolist() == [0.1, 0.25, 0.35, 0.4]
    assert np.isnan(cols["losses/muav_critic_loss"]).all()   # empty cells read as NaN


def test_reward_sum_is_the_team_sum_and_the_label_comes_from_the_config(tmp_path):
    run = load_run(_run(tmp_path, "a", [_row(10, 0.1, ret_m=-10.0, ret_c=20.0)], algo="maddpg"))
    assert run.label == "maddpg" and (run.n_muav, run.n_cuav) == (2, 1)
    assert run.reward_sum.tolist() == [2 * -10.0 + 1 * 20.0]
    # a team override in the config counts; a view other than local is named in the label
    run = load_run(_run(tmp_path, "b", [_row(10, 0.1, ret_m=-10.0, ret_c=20.0)], team="3m2c", view="global"))
    assert run.label == "hgam (global view)" and run.reward_sum.tolist() == [3 * -10.0 + 2 * 20.0]


def test_ema_is_bias_corrected():
    assert ema(np.array([1.0, 1.0, 1.0]), 0.6).tolist() == pytest.approx([1.0, 1.0, 1.0])
    # acc: 0.5 * 0 = 0 (norm 0.5) -> 0; 0.5 * 0 + 0.5 * 1 = 0.5 (norm 0.75) -> 2/3
    assert ema(np.array([0.0, 1.0]), 0.5).tolist() == pytest.approx([0.0, 2 / 3])
    assert ema(np.array([2.0, np.nan, 2.0]), 0.9).tolist() == pytest.approx([2.0, 2.0, 2.0])


def test_seeds_are_averaged_over_the_range_all_reach():
    a = (np.array([0.0, 100.0, 200.0]), np.array([0.0, 1.0, 2.0]))
    b = (np.array([50.0, 150.0]), np.array([1.0, 2.0]))          # y = x / 100 + 0.5
    x, mean, lo, hi = aggregate([a, b])
    assert x[0] == 50.0 and x[-1] == 150.0
    assert np.allclose(mean, x / 100 + 0.25) and np.allclose(lo, x / 100) and np.allclose(hi, x / 100 + 0.5)
    x1, m1, lo1, hi1 = aggregate([a])
    assert np.array_equal(x1, a[0]) and np.array_equal(m1, a[1]) and np.array_equal(lo1, hi1)


def test_legend_names_seed_count_steps_and_wall_time(tmp_path):
    runs = [load_run(_run(tmp_path, f"s{i}", [_row(10, 0.1), _row(2_000_000, 0.5, wall=7200.0)])) for i in range(3)]
    assert legend_label("hgam", runs) == "hgam · 3 seeds (mean, band min-max) · 2M steps in 2.0 h wall"
    assert legend_label("hgam", runs[:1]).startswith("hgam · 1 run · 2M steps")


def test_plot_writes_a_png_of_the_documented_size(tmp_path):
    steps = np.arange(1, 41) * 16_000
    dirs = []
    for algo, n_seeds, top in (("hgam", 3, 0.9), ("maddpg", 2, 0.6), ("maac", 1, 0.2)):
        for s in range(n_seeds):
            rng = np.random.default_rng(s)
            c = top * (1 - np.exp(-steps / 2e5)) + rng.normal(0, 0.02, len(steps))
            dirs.append(_run(tmp_path, f"{algo}-s{s}", [_row(int(x), float(v), length=50 + 400 * v)
                                                        for x, v in zip(steps, c, strict=True)], algo=algo))
    path = plot_training_curves(dirs, tmp_path / "out" / "curves.png", title="synthetic")
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.shape[:2] == (round(FIG_SIZE_IN[1] * DPI), round(FIG_SIZE_IN[0] * DPI))
    # explicit labels regroup: here every run is its own curve
    plot_training_curves(dirs, tmp_path / "each.png", labels=[d.name for d in dirs], smooth=0.0)
    assert (tmp_path / "each.png").stat().st_size > 10_000


def test_bad_inputs_say_what_to_fix(tmp_path):
    with pytest.raises(HgamFlyError, match="at least one run"):
        plot_training_curves([], tmp_path / "x.png")
    with pytest.raises(HgamFlyError, match=r"no progress\.csv"):
        plot_training_curves([tmp_path], tmp_path / "x.png")
    d = _run(tmp_path, "empty", [])
    with pytest.raises(HgamFlyError, match="no logged rows"):
        plot_training_curves([d], tmp_path / "x.png")
    with pytest.raises(HgamFlyError, match="one label per run"):
        plot_training_curves([d], tmp_path / "x.png", labels=["a", "b"])


def test_validation_rows_make_their_own_panel_and_leave_the_training_curves_alone(tmp_path):
    rows = [_row(1000, 0.2), {"env_steps": 1000, "validation/C": 0.5}, _row(2000, 0.3),
            {"env_steps": 3000, "validation/C": 0.7}, _row(4000, 0.4)]
    run = load_run(_run(tmp_path, "v", rows))
    assert list(run.env_steps) == [1000, 2000, 4000] and list(run.C) == [0.2, 0.3, 0.4]
    assert list(run.validation_steps) == [1000, 3000] and list(run.validation_C) == [0.5, 0.7]
    import matplotlib.image as mpimg

    img = mpimg.imread(plot_training_curves([run.path], tmp_path / "v.png"))
    assert img.shape[1] == round(FIG_SIZE_IN[0] * 4 / 3 * DPI)      # a fourth panel
