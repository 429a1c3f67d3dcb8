"""``hgam-fly sweep FILE``: a search over training settings on Ray Tune, scored on validation seeds.

    sweep = load_sweep("benchmarks/sweep-recipe.yaml")
    board = run_sweep(sweep, out="runs/sweep", ray="local")     # the leaderboard, best first

A sweep file (YAML, validated when loaded; an error names the file and the field):

    profile: paper-2m1c          # shipped name or a path
    algo: hgam
    budget: 40000                # env steps per trial, the recipe's phases fitted into it
    trials: 8                    # the first one is the recipe's own settings (the default)
    seed: 0                      # every trial's run seed: trials differ by their settings only
    validations: 4               # validations per trial, also the early-stopping rungs
    validation_episodes: 32      # episodes per validation (seeds 10000..: never evaluation seeds)
    search: optuna               # Optuna's TPE sampler, or random
    early_stopping: {grace: 2, reduction_factor: 2}   # ASHA on validation C; null: none
    cpus_per_trial: 1
    base: {bc_floor_cuav: 0.2}   # settings every trial gets (TrainConfig fields, ddpg.X, maac.X)
    space:                       # the settings searched, each one of:
      noise_start: {uniform: [0.05, 0.4]}
      ddpg.lr_actor: {loguniform: [1.0e-5, 1.0e-3]}
      dagger_rounds: {int: [1, 6]}
      bc_floor: {choice: [0.0, 0.1, 0.2]}

Each trial is an ordinary training run in ``OUT/trials/<trial>/`` (a path every node must see on
a cluster). It reports its validation C (the mean over ``validation_episodes`` validation
episodes of its deterministic actors) at each validation; a trial's score is its best. ASHA stops
the trials that trail at a rung. ``OUT/leaderboard.csv`` and ``OUT/leaderboard.md`` list every
trial, best first, with whether the best beats the default; ``OUT/best/`` is a copy of the best
trial's run folder.
"""

from __future__ import annotations

import csv
import math
import shutil
import time
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from hgam_fly.config_files import describe_validation_error, read_yaml_mapping
from hgam_fly.errors import SweepFileError
from hgam_fly.jsonio import write_json

METRIC = "validation_C"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Range(_Strict):
    """One searched setting: exactly one of the four kinds."""

    uniform: tuple[float, float] | None = None
    loguniform: tuple[float, float] | None = None
    int: tuple[int, int] | None = None
    choice: tuple[Any, ...] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> Range:
        kinds = [k for k in ("uniform", "loguniform", "int", "choice") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of uniform: [lo, hi], loguniform: [lo, hi], int: [lo, hi], "
                             f"choice: [a, b, ...]; got {kinds or 'none'}")
        kind = kinds[0]
        value = getattr(self, kind)
        if kind == "choice":
            if len(value) < 1:
                raise ValueError("choice needs at least one value")
        elif not value[0] < value[1]:
            raise ValueError(f"{kind}: [lo, hi] needs lo < hi, got {list(value)}")
        elif kind == "loguniform" and value[0] <= 0:
            raise ValueError(f"loguniform: [lo, hi] needs lo > 0, got {list(value)}")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in ("uniform", "loguniform", "int", "choice") if getattr(self, k) is not None)


class EarlyStopping(_Strict):
    grace: Annotated[int, Field(ge=1)] = 2                    # rungs a trial always runs
    reduction_factor: Annotated[float, Field(gt=1)] = 2.0


class Sweep(_Strict):
    profile: str = "paper-2m1c"
    algo: Literal["hgam", "maddpg", "maac"] = "hgam"
    budget: Annotated[int, Field(ge=1000)]
    trials: Annotated[int, Field(ge=1, le=10_000)]
    seed: Annotated[int, Field(ge=0, lt=2**20)] = 0
    validations: Annotated[int, Field(ge=1, le=100)] = 4
    validation_episodes: Annotated[int, Field(ge=1, le=10_000)] = 32
    search: Literal["optuna", "random"] = "optuna"
    early_stopping: EarlyStopping | None = EarlyStopping()
    cpus_per_trial: Annotated[float, Field(gt=0)] = 1.0
    num_envs: Annotated[int, Field(ge=1)] = 16
    base: dict[str, Any] = {}
    space: dict[str, Range]

    @field_validator("space")
    @classmethod
    def _space_not_empty(cls, space: dict) -> dict:
        if not space:
            raise ValueError("a sweep searches at least one setting")
        return space

    @model_validator(mode="after")
    def _settings_exist(self) -> Sweep:
        for group, names in (("base", self.base), ("space", self.space)):
            for name in names:
                problem = _setting_problem(name, self.base.get(name) if group == "base" else None)
                if problem:
                    raise ValueError(f"{group}.{name}: {problem}")
        return self


def _setting_problem(name: str, value: Any) -> str | None:
    """Why ``name`` (``value``, when given) is no TrainConfig setting, or None."""
    from hgam_fly.learning.config import TrainConfig, apply_setting

    if name in ("profile", "algo", "seed", "budget", "out"):
        return "is set by the sweep itself (its top-level fields), not per trial"
    try:
        apply_setting(TrainConfig(), f"{name}={'1' if value is None else value}")
    except ValueError as exc:
        return str(exc)
    return None


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; :class:`SweepFileError` names the file and each bad field."""
    path = Path(path)
    if not path.is_file():
        raise SweepFileError(f"{path}: no such sweep file.")
    raw = read_yaml_mapping(path, SweepFileError, "sweep")
    try:
        sweep = Sweep.model_validate(raw)
    except ValidationError as err:
        raise SweepFileError(describe_validation_error(err, str(path), "sweep")) from None
    profile = Path(sweep.profile)
    if profile.suffix in (".yaml", ".yml") and not profile.is_absolute():
        sweep = sweep.model_copy(update={"profile": str((path.parent / profile).resolve())})
    return sweep


# ---------------------------------------------------------------------------- the trials


def trial_config(sweep: Sweep, settings: dict[str, Any], out: str):
    """The TrainConfig of one trial: the recipe, the sweep's base settings, then the trial's."""
    from hgam_fly.learning.config import TrainConfig, apply_setting, recipe_settings

    cfg = TrainConfig(profile=sweep.profile, algo=sweep.algo, seed=sweep.seed, budget=sweep.budget, out=out,
                      num_envs=sweep.num_envs, validate_episodes=sweep.validation_episodes,
                      validate_every=max(1, sweep.budget // sweep.validations), **recipe_settings())
    for name, value in {**sweep.base, **settings}.items():
        apply_setting(cfg, f"{name}={value}")
    return cfg


def default_settings(sweep: Sweep) -> dict[str, Any]:
    """The searched settings' values in the recipe with the sweep's base: the default trial."""
    cfg = trial_config(sweep, {}, out="unused")
    values = {}
    for name in sweep.space:
        target = cfg
        head, _, leaf = name.rpartition(".")
        if head:
            target = getattr(cfg, head)
        values[name] = getattr(target, leaf)
    return values


def _trainable(sweep_dict: dict, out: str):
    """The function Ray Tune runs per trial (its config: the trial's settings)."""

    def run_trial(settings: dict[str, Any]) -> None:
        from ray import tune

        from hgam_fly.learning.train import train

        sweep = Sweep.model_validate(sweep_dict)
        name = tune.get_context().get_trial_name()
        run_dir = Path(out) / "trials" / name
        cfg = trial_config(sweep, settings, str(run_dir))
        t0 = time.perf_counter()

        def progress(tr, row) -> None:
            if "validation/C" in row:
                tune.report({METRIC: row["validation/C"], "validation_F": row["validation/F"],
                             "env_steps": tr.env_steps, "wall_s": time.perf_counter() - t0, "run_dir": str(run_dir)})

        train(cfg, progress=progress)

    return run_trial


def _search_space(sweep: Sweep) -> dict:
    from ray import tune

    space = {}
    for name, r in sweep.space.items():
        v = getattr(r, r.kind)
        if r.kind == "uniform":
            space[name] = tune.uniform(*v)
        elif r.kind == "loguniform":
            space[name] = tune.loguniform(*v)
        elif r.kind == "int":
            space[name] = tune.randint(v[0], v[1] + 1)      # randint's upper bound is exclusive
        else:
            space[name] = tune.choice(list(v))
    return space


def run_sweep(sweep: Sweep, out: str | Path, ray: str = "local", show=None) -> list[dict]:
    """Run the sweep's trials on Ray Tune and write the leaderboard (see the module docstring);
    returns its rows, best first. ``show(text)`` gets one line per validation of any trial."""
    from hgam_fly.learning.seeds import import_ray, ray_init_args

    ray_mod = import_ray()
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler

    out = Path(out).resolve()
    (out / "trials").mkdir(parents=True, exist_ok=True)
    started_here = not ray_mod.is_initialized()
    if started_here:
        ray_mod.init(**ray_init_args(ray, threads_per_task=max(1, int(sweep.cpus_per_trial))))
    try:
        default = default_settings(sweep)
        if sweep.search == "optuna":
            from ray.tune.search.optuna import OptunaSearch

            search = OptunaSearch(metric=METRIC, mode="max", points_to_evaluate=[default], seed=sweep.seed)
        else:
            from ray.tune.search.basic_variant import BasicVariantGenerator

            search = BasicVariantGenerator(points_to_evaluate=[default], random_state=sweep.seed)
        es = sweep.early_stopping
        scheduler = (ASHAScheduler(metric=METRIC, mode="max", max_t=sweep.validations + 1, grace_period=es.grace,
                                   reduction_factor=es.reduction_factor) if es is not None else FIFOScheduler())

        class _Lines(tune.Callback):
            def __init__(self, show):
                self.show = show

            def __getstate__(self):     # Tune saves its callbacks with the experiment; a console is no state
                return {"show": None}

            def on_trial_result(self, iteration, trials, trial, result, **info):
                if self.show is not None:
                    settings = ", ".join(f"{k} {_fmt(v)}" for k, v in trial.config.items())
                    self.show(f"{trial.trial_id} ({settings}): validation C {result[METRIC]:.3f} at "
                              f"{result['env_steps']:,} env steps")

        tuner = tune.Tuner(
            tune.with_resources(_trainable(sweep.model_dump(), str(out)), {"cpu": sweep.cpus_per_trial}),
            param_space=_search_space(sweep),
            tune_config=tune.TuneConfig(search_alg=search, scheduler=scheduler, num_samples=sweep.trials,
                                        metric=None if es is not None else METRIC,
                                        mode=None if es is not None else "max"),
            run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=0, callbacks=[_Lines(show)]))
        grid = tuner.fit()
        rows = _leaderboard(grid, default, sweep)
    finally:
        if started_here:
            ray_mod.shutdown()
    _write_leaderboard(rows, out, sweep)
    return rows


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _leaderboard(grid, default: dict, sweep: Sweep) -> list[dict]:
    rows = []
    for k, res in enumerate(grid):
        df = res.metrics_dataframe
        scores = [] if df is None or METRIC not in df else [float(x) for x in df[METRIC] if x == x]
        last = {} if df is None or not len(df) else df.iloc[-1].to_dict()
        settings = {name: res.config.get(name) for name in sweep.space}
        rows.append({"trial": res.metrics.get("trial_id", f"trial-{k}") if res.metrics else f"trial-{k}",
                     **{f"set:{n}": v for n, v in settings.items()},
                     "default": all(_same(settings[n], default[n]) for n in sweep.space),
                     "best_validation_C": max(scores) if scores else math.nan,
                     "last_validation_C": scores[-1] if scores else math.nan,
                     "validations": len(scores), "env_steps": int(last.get("env_steps", 0) or 0),
                     "wall_s": round(float(last.get("wall_s", 0.0) or 0.0), 1),
                     "stopped_early": int(last.get("env_steps", 0) or 0) < sweep.budget,
                     "error": str(res.error) if res.error else "", "run_dir": last.get("run_dir", "")})
    rows.sort(key=lambda r: -r["best_validation_C"] if r["best_validation_C"] == r["best_validation_C"] else math.inf)
    return rows


def _same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return math.isclose(float(a), float(b), rel_tol=1e-9)
        except (TypeError, ValueError):
            return False
    return a == b


def verdict(rows: list[dict]) -> str:
    """One sentence: does the best trial beat the default on validation C?"""
    scored = [r for r in rows if r["best_validation_C"] == r["best_validation_C"]]
    default = next((r for r in scored if r["default"]), None)
    if not scored:
        return "no trial reported a validation."
    best = scored[0]
    if default is None:
        return ("the default trial reported no validation; the best trial scored validation C "
                f"{best['best_validation_C']:.3f}.")
    if best is default:
        return (f"the default settings scored best (validation C {default['best_validation_C']:.3f}): no trial beat "
                "the default.")
    gain = best["best_validation_C"] - default["best_validation_C"]
    return (f"the best trial beats the default on validation C: {best['best_validation_C']:.3f} against "
            f"{default['best_validation_C']:.3f} (+{gain:.3f}).")


def _write_leaderboard(rows: list[dict], out: Path, sweep: Sweep) -> None:
    if not rows:
        return
    fields = list(rows[0])
    tmp = out / "leaderboard.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(out / "leaderboard.csv")
    names = [n for n in sweep.space]
    lines = [f"# Sweep: {sweep.algo} on {sweep.profile}, {sweep.trials} trials of {sweep.budget:,} env steps",
             "", f"Scored on validation episodes (seeds 10000.., {sweep.validation_episodes} per validation, "
             f"{sweep.validations} validations and one after the imitation phase); a trial's score is its best.",
             "", f"Verdict: {verdict(rows)}", "",
             "| rank | trial | " + " | ".join(names) + " | best validation C | validations | env steps | wall s | |",
             "| --- | --- | " + " | ".join("---" for _ in names) + " | --- | --- | --- | --- | --- |"]
    for k, r in enumerate(rows, 1):
        note = "default" if r["default"] else ("stopped early" if r["stopped_early"] else "")
        if r["error"]:
            note = f"failed: {r['error'][:60]}"
        score = r["best_validation_C"]
        lines.append(f"| {k} | {r['trial']} | " + " | ".join(_fmt(r[f'set:{n}']) for n in names)
                     + f" | {'n/a' if score != score else f'{score:.3f}'} | {r['validations']} | {r['env_steps']:,} "
                       f"| {r['wall_s']:.0f} | {note} |")
    (out / "leaderboard.md").write_text("\n".join(lines) + "\n")
    write_json(out / "sweep.json", {"sweep": sweep.model_dump(), "verdict": verdict(rows), "leaderboard": rows})
    best = next((r for r in rows if r["run_dir"] and Path(r["run_dir"]).is_dir()), None)
    if best is not None:
        target = out / "best"
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(best["run_dir"], target, ignore=shutil.ignore_patterns("replay.npz"))


__all__ = ["Sweep", "SweepFileError", "load_sweep", "run_sweep", "trial_config", "verdict"]
