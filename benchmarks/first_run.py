"""The first run after an install, against the second: ``pip install .`` into a fresh virtual
environment, then ``hgam-fly sim --uavs 2m1c`` twice, each timed whole (start-up included);
``--repeats`` times, each in its own fresh environment.

    python benchmarks/first_run.py --repeats 3 --json docs/figures/first-run.json

The fresh environment has empty caches, as a new machine has: numba's (beside the installed
package), the MAVLink dialect's and matplotlib's (``XDG_CACHE_HOME`` and ``MPLCONFIGDIR`` point into
a temporary folder for both runs). The target: the first run at most twice the second, in every
repeat. Beside each run, the share of the machine's CPU time the hypervisor took for others
(``steal`` in ``/proc/stat``), since a shared host can slow one run of a pair and not the other.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

TARGET = 2.0


def _cpu_times() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs since boot; (0, 0) where /proc/stat has no steal column."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return 0, 0
    values = [int(x) for x in fields[:8]]
    return (values[7], sum(values)) if len(values) == 8 else (0, 0)


def _timed(cmd: list[str], **kw) -> tuple[float, float]:
    """Wall seconds of ``cmd``, and the share of CPU time stolen from this machine meanwhile."""
    steal0, total0 = _cpu_times()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    wall = time.perf_counter() - t0
    steal1, total1 = _cpu_times()
    return wall, (steal1 - steal0) / max(total1 - total0, 1)


def trial() -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="hgam-first-run-") as tmp:
        tmp = Path(tmp)
        venv = tmp / "venv"
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
        subprocess.run([*pip, "--upgrade", "pip"], check=True, stdout=subprocess.DEVNULL)
        install_s, _ = _timed([*pip, str(ROOT)])
        env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(tmp), "XDG_CACHE_HOME": str(tmp / "cache"),
               "MPLCONFIGDIR": str(tmp / "mpl")}
        work = tmp / "work"
        work.mkdir()
        sim = [str(venv / "bin" / "hgam-fly"), "sim", "--uavs", "2m1c"]
        first_s, first_steal = _timed(sim, cwd=work, env=env)
        second_s, second_steal = _timed(sim, cwd=work, env=env)
    return {"install_s": round(install_s, 1), "first_s": round(first_s, 1), "second_s": round(second_s, 1),
            "first_over_second": round(first_s / second_s, 2), "first_steal": round(first_steal, 3),
            "second_steal": round(second_steal, 3)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="fresh installs, each with its pair of runs (default 3)")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error(f"--repeats must be at least 1, got {args.repeats}")
    trials = []
    for k in range(args.repeats):
        t = trial()
        trials.append(t)
        print(f"{k + 1}/{args.repeats}: pip install . {t['install_s']:.1f} s; first hgam-fly sim --uavs 2m1c "
              f"{t['first_s']:.1f} s, second {t['second_s']:.1f} s (first / second {t['first_over_second']:.2f}, "
              f"target <= {TARGET:.0f}; CPU stolen by the host {100 * t['first_steal']:.0f}% / "
              f"{100 * t['second_steal']:.0f}%)", flush=True)
    worst = max(t["first_over_second"] for t in trials)
    result = {"trials": trials, "worst_first_over_second": worst, "target_first_over_second": TARGET}
    print(f"worst first / second {worst:.2f} of {len(trials)} (target <= {TARGET:.0f})")
    if args.json:
        write_json(args.json, {**result, "run": {**provenance([]), "command": "python benchmarks/first_run.py "
                                                 f"--repeats {args.repeats}"}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
