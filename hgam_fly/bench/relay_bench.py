"""The team relay degraded: the same seeds flown with the nominal relay and with a lossy, late one.

    hgam-fly bench relay --seeds 5 --loss 0.3 --latency 0.3
    result = run_relay_bench(seeds=range(5), loss=0.3, latency_s=0.3)
    print(format_relay_bench(result))

Each seed is one whole mission over MAVLink (:func:`hgam_fly.sim.team.fly_mission`, lockstep,
one agent process per UAV) flown twice: with the simulator's nominal relay (``SimConfig``:
50 ms latency, 20 ms jitter, no loss) and with ``loss`` of every copy lost and ``latency_s``
latency (the same jitter). The figures are C and D per seed and their means, and the relative
drop of mean C, ``(C_nominal - C_degraded) / C_nominal`` (the figure to hold: at most 10% at
30% loss and 300 ms). Team mates' states reach each agent only through the relay; its own
mission payload and lasers do not go through it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np


def run_relay_bench(seeds: Iterable[int] = range(5), policy: str = "greedy", profile: str = "paper-2m1c",
                    loss: float = 0.3, latency_s: float = 0.3, tlog_dir: str | Path = "runs/bench-relay",
                    progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    from hgam_fly.sim.team import fly_mission

    links = {"nominal": {}, "degraded": {"relay_loss": loss, "relay_latency_s": latency_s}}
    rows = []
    for seed in seeds:
        row: dict[str, Any] = {"seed": int(seed)}
        for name, relay in links.items():
            result = fly_mission(profile, policy=policy, seed=int(seed), lockstep=True,
                                 tlog_dir=Path(tlog_dir) / name, **relay)
            row[name] = {"C": result.metrics["C"], "D": result.metrics["D"], "steps": result.steps,
                         "cause": result.cause, "relay": result.relay, "wall_s": result.wall_s}
            if progress is not None:
                progress(f"seed {seed} {name:>8}: {result.summary()}")
        rows.append(row)
    mean = {name: {k: float(np.mean([r[name][k] for r in rows])) for k in ("C", "D")} for name in links}
    c_nom, c_deg = mean["nominal"]["C"], mean["degraded"]["C"]
    return {"profile": profile, "policy": policy, "loss": loss, "latency_s": latency_s,
            "seeds": [r["seed"] for r in rows], "episodes": rows, "mean": mean,
            "c_relative_drop": (c_nom - c_deg) / c_nom if c_nom > 0 else float("nan")}


def format_relay_bench(result: dict[str, Any]) -> str:
    m = result["mean"]
    lines = [f"team relay, {result['policy']} on {result['profile']}, seeds {result['seeds']}: nominal "
             f"(50 ms, no loss) vs {result['loss']:.0%} loss at {result['latency_s'] * 1e3:.0f} ms latency"]
    for r in result["episodes"]:
        n, d = r["nominal"], r["degraded"]
        lines.append(f"  seed {r['seed']}: C {n['C']:.3f} -> {d['C']:.3f}, D {n['D']:.3f} -> {d['D']:.3f} "
                     f"({n['cause']} / {d['cause']}; lost {d['relay'].get('lost', 0)} of "
                     f"{d['relay'].get('lost', 0) + d['relay'].get('delivered', 0)} copies)")
    lines.append(f"  mean: C {m['nominal']['C']:.3f} -> {m['degraded']['C']:.3f} (relative drop "
                 f"{result['c_relative_drop']:+.1%}), D {m['nominal']['D']:.3f} -> {m['degraded']['D']:.3f}")
    return "\n".join(lines)
