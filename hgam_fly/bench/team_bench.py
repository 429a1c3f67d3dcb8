"""A team on external autopilots against the same agents beside our simulator, paired by seed.

    hgam-fly bench team --episodes 60                          # fly --team vs sim, seeds 0..59
    hgam-fly bench team --episodes 60 --loss 0.3 --latency 0.3 # the same over a degraded team link
    hgam-fly bench team --episodes 1 --kill 2@200              # one agent killed at step 200

``team``: the vehicles alone (``hgam-fly sim --no-agents --lockstep``, no mission profile: they know
nothing of the mission) and ``hgam-fly fly --team`` against them: each agent's shadow mission on
its own, the mates heard over the team link (:mod:`hgam_fly.agent.squad`). ``sim``: the same
policy's agents beside the simulator with its mission world and relay (``hgam-fly sim``,
:func:`hgam_fly.sim.team.fly_mission`). Both fly episode seeds ``seed .. seed + episodes - 1`` in
lockstep. The figures: each metric's mean per side, the mean paired difference ``team - sim``
with its 95% interval (t over the seeds), the relative gap of the means, the collisions and
depletions, whether the members' worlds agreed, and for a kill the lockstep clock's steps per
wall second before and after the kill.
"""

from __future__ import annotations

import argparse
import math
import statistics
import threading
import time
from pathlib import Path
from typing import Any

from hgam_fly.world.metrics import METRICS, summarize

LABELS = {"C": "C", "omega": "ω", "upsilon": "υ", "D": "D", "F": "F"}
# two-sided 95% t quantiles by degrees of freedom (normal beyond 30)
_T95 = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26, 10: 2.23, 15: 2.13,
        20: 2.09, 30: 2.04}


def _t95(dof: int) -> float:
    if dof <= 0:
        return math.nan
    best = min((k for k in _T95 if k >= dof), default=None)
    return _T95[best] if best is not None else 1.96


def paired(team: list[float], sim: list[float]) -> dict[str, float]:
    """Mean paired difference team - sim, its 95% interval half-width, and the relative gap of the means."""
    d = [a - b for a, b in zip(team, sim, strict=True) if math.isfinite(a) and math.isfinite(b)]
    n = len(d)
    mean = statistics.fmean(d) if d else math.nan
    half = _t95(n - 1) * statistics.stdev(d) / math.sqrt(n) if n > 1 else math.nan
    sim_mean = statistics.fmean([b for b in sim if math.isfinite(b)]) if sim else math.nan
    return {"mean_diff": mean, "ci95": half, "n": n,
            "relative": (statistics.fmean([a for a in team if math.isfinite(a)]) / sim_mean - 1.0)
            if sim_mean else math.nan}


class _Vehicles:
    """The vehicles alone, lockstep, no mission: what the PX4 SITL instances would be."""

    def __init__(self, team: str, airframe: str, world: str, base_port: int | None = None):
        from hgam_fly.sim.runner import SimConfig, Simulator, make_fleet
        from hgam_fly.sim.team import FLY_PERIOD_S

        self.sim = Simulator(make_fleet(team, airframe=airframe, world=world),
                             SimConfig(realtime=False, period_s=FLY_PERIOD_S, tlog_dir=None, base_port=base_port,
                                       bind_base_port=None if base_port is None else base_port + 2000))
        self.port = self.sim.endpoints[0].remote[1]
        self.steps: list[tuple[float, int]] = []          # (wall s, clock step), sampled
        self._stop = threading.Event()
        self.thread = self.sim.start_background(max_wall_s=3600.0)
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()

    def _sample(self) -> None:
        while not self._stop.is_set():
            self.steps.append((time.perf_counter(), self.sim.clock.step))
            time.sleep(0.1)

    def rate(self, t0: float, t1: float) -> float:
        """Clock steps per wall second between wall times t0 and t1."""
        inside = [(t, s) for t, s in self.steps if t0 <= t <= t1]
        if len(inside) < 2:
            return math.nan
        (ta, sa), (tb, sb) = inside[0], inside[-1]
        return (sb - sa) / (tb - ta) if tb > ta else math.nan

    def close(self) -> None:
        self._stop.set()
        self.sim.stop()
        self.thread.join(10.0)
        self.sim.close()


def _fly_args(policy: str, profile: str, seed: int, port: int, run_dir: Path, loss: float, latency_s: float,
              team: str) -> argparse.Namespace:
    from hgam_fly.agent.cli import add_fly_arguments
    from hgam_fly.link.team import DEFAULT_TEAM_LINK

    parser = argparse.ArgumentParser()
    add_fly_arguments(parser)
    return parser.parse_args(["--team", team, "--connect", f"udpin://127.0.0.1:{port}", "--profile", profile,
                              "--policy", policy, "--episode-seed", str(seed), "--lockstep", "--arm",
                              "--team-link", DEFAULT_TEAM_LINK, "--run-dir", str(run_dir),
                              "--team-link-loss", str(loss), "--team-link-latency", str(latency_s),
                              "--max-wall", "600"])


def run_team_bench(policy: str = "hgam", profile: str = "paper-2m1c", episodes: int = 20, seed: int = 0,
                   loss: float = 0.0, latency_s: float = 0.0, kill: dict[int, int] | None = None,
                   with_sim: bool = True, out_dir: str = "runs/bench-team", progress=None) -> dict[str, Any]:
    from hgam_fly.agent.squad import fly_team
    from hgam_fly.link.tlog import new_run_dir
    from hgam_fly.profile import load_profile
    from hgam_fly.sim.team import fly_mission

    prof = load_profile(profile)
    out = new_run_dir(out_dir)          # a fresh folder: no member's file of an earlier run is read back
    team_rows, sim_rows, kills = [], [], []
    for k in range(episodes):
        s = seed + k
        vehicles = _Vehicles(str(prof.team), "sih-quad", "paper")
        try:
            t0 = time.perf_counter()
            killed_at: list[float] = []

            def note(line: str, mark=killed_at) -> None:
                if kill and not mark and any(f"team step {at}/" in line for at in kill.values()):
                    mark.append(time.perf_counter())

            summary = fly_team(_fly_args(policy, profile, s, vehicles.port, out / f"team-{s}", loss,
                                         latency_s, str(prof.team)), progress=note, kill_at_step=kill)
            t1 = time.perf_counter()
        finally:
            vehicles.close()
        m = summary["metrics"]
        team_rows.append({"seed": s, "steps": summary["steps"], "cause": summary["cause"], **m,
                          "agree": summary["agree"], "disagreements": summary["disagreements"],
                          "estimated": summary["estimated"], "wall_s": summary["wall_s"]})
        if kill:
            at = killed_at[0] if killed_at else math.nan
            kills.append({"seed": s, "killed": summary["killed"],
                          "steps_per_s_before": vehicles.rate(t0, at) if killed_at else math.nan,
                          "steps_per_s_after": vehicles.rate(at, t1) if killed_at else math.nan,
                          "lost_in_worlds": [mm["lost"] for mm in summary["members"] if mm]})
        if with_sim:
            res = fly_mission(profile, policy=policy, seed=s, lockstep=True, tlog_dir=out / "sim")
            sim_rows.append({"seed": s, "steps": res.steps, "cause": res.cause, **res.metrics, "wall_s": res.wall_s})
        if progress is not None:
            line = f"seed {s}: team C {m['C']:.3f} D {m['D']:.3f} ({summary['cause']}, worlds " \
                   f"{'agree' if summary['agree'] else 'differ'})"
            if with_sim:
                line += f"; sim C {sim_rows[-1]['C']:.3f} D {sim_rows[-1]['D']:.3f}"
            progress(line)
    result: dict[str, Any] = {"policy": policy, "profile": profile, "episodes": episodes, "seed": seed,
                              "loss": loss, "latency_s": latency_s, "team": team_rows, "sim": sim_rows,
                              "kills": kills, "tables": {"team": summarize(team_rows)}}
    ended = {"team": team_rows}
    if with_sim:
        result["tables"]["sim"] = summarize(sim_rows)
        result["paired"] = {k: paired([r[k] for r in team_rows], [r[k] for r in sim_rows]) for k in METRICS}
        ended["sim"] = sim_rows
    result["endings"] = {side: {"collision": sum(r["cause"] == "collision" for r in rows),
                                "depleted": sum(r["cause"] == "depleted" for r in rows)}
                         for side, rows in ended.items()}
    result["worlds_agreed"] = sum(bool(r["agree"]) for r in team_rows)
    return result


def format_team_bench(r: dict[str, Any]) -> str:
    link = f"team link loss {r['loss']:.0%}, latency {r['latency_s'] * 1e3:.0f} ms" if r["loss"] or r["latency_s"] \
        else "team link nominal (loopback)"
    lines = [f"{r['policy']} on {r['profile']}, seeds {r['seed']}..{r['seed'] + r['episodes'] - 1}, lockstep; {link}"]
    t, s = r["tables"]["team"], r["tables"].get("sim")
    for key, label in LABELS.items():
        row = f"  {label:2} fly --team {t[key]['mean']:.3f}"
        if s is not None:
            p = r["paired"][key]
            row += (f" | sim {s[key]['mean']:.3f} | paired diff {p['mean_diff']:+.3f} ± {p['ci95']:.3f} "
                    f"({100 * p['relative']:+.1f}%)")
        lines.append(row)
    lines.append("  endings (collision / depleted): " + ", ".join(
        f"{side} {e['collision']} / {e['depleted']}" for side, e in r["endings"].items()))
    lines.append(f"  members' worlds agreed in {r['worlds_agreed']} of {r['episodes']} missions")
    for kk in r["kills"]:
        lines.append(f"  seed {kk['seed']}: killed {kk['killed']}; lockstep clock {kk['steps_per_s_before']:.0f} -> "
                     f"{kk['steps_per_s_after']:.0f} steps/s; lost in the others' worlds: {kk['lost_in_worlds']}")
    return "\n".join(lines)
