"""What every command group shares: the two consoles, metric labels, a stat's format, JSON out."""

from __future__ import annotations

import math

from rich.console import Console

from hgam_fly.jsonio import write_json

console = Console(stderr=True)   # progress and notes
out = Console()                  # results

METRIC_LABELS = {"C": "C", "omega": "ω", "upsilon": "υ", "D": "D", "F": "F"}


def fmt_metric(value) -> str:
    """A metric to three decimals; ``n/a`` for an undefined one (None or NaN)."""
    return "n/a" if value is None or value != value else f"{value:.3f}"


def fmt_stat(stat: dict) -> str:
    """``mean ± ci95``; ``n/a`` for an undefined figure (None or NaN)."""
    mean, ci = stat["mean"], stat["ci95"]
    if mean is None or math.isnan(mean):
        return "n/a"
    return f"{mean:.3f}" if ci is None or math.isnan(ci) else f"{mean:.3f} ± {ci:.3f}"


def save_json(path: str, obj) -> None:
    """Write a command's ``--json`` file (strict JSON, its provenance under ``"run"``) and say so;
    a list of results is written as ``{"results": [...], "run": ...}``."""
    from hgam_fly.provenance import provenance

    body = dict(obj) if isinstance(obj, dict) else {"results": list(obj)}
    write_json(path, {**body, "run": provenance()})
    console.print(f"wrote {path}")
