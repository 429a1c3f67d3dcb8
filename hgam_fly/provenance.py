"""Where a figure came from: the command, the code (version, git commit and its date when run from a
checkout) and the machine. Every ``--json`` file carries it under ``"run"``, so a table generated
from the file (``benchmarks/report.py``) names the command that reproduces it and the code it ran on."""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
import time
from functools import lru_cache
from pathlib import Path

import hgam_fly

CODE_PATHS = ("hgam_fly", "benchmarks", "policies", "mission_profiles", "sim", "pyproject.toml")


@lru_cache(maxsize=1)
def code_version() -> dict:
    """The git commit (and its date, and whether code has uncommitted changes) this process runs,
    read once: a long run reports the code it started on."""
    root = Path(hgam_fly.__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return {"commit": None, "code_date": None, "dirty": None}
    try:
        commit, date = subprocess.run(["git", "-C", str(root), "log", "-1", "--format=%H %cs"], capture_output=True,
                                      text=True, timeout=5, check=True).stdout.split()
        # the code that makes figures, not the figures and documents a run writes
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
                                     *CODE_PATHS], capture_output=True, text=True, timeout=5).stdout.strip())
        return {"commit": commit, "code_date": date, "dirty": dirty}
    except (OSError, subprocess.SubprocessError, ValueError):
        return {"commit": None, "code_date": None, "dirty": None}


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance(argv: list[str] | None = None) -> dict:
    """The ``"run"`` block: command, version, commit, code date, time, machine."""
    args = sys.argv[1:] if argv is None else argv
    return {"command": "hgam-fly " + shlex.join(args), "version": hgam_fly.__version__, **code_version(),
            "at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "machine": {"cpu": _cpu(), "cores": os.cpu_count(), "python": platform.python_version()}}
