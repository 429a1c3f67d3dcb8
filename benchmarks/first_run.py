"""The first run after an install, against the second: ``pip install .`` into a fresh virtual
environment, then ``hgam-fly sim --uavs 2m1c`` twice, each timed whole (start-up included).

    python benchmarks/first_run.py --json docs/figures/first-run.json

The fresh environment has empty caches, as a new machine has: numba's (beside the installed
package), the MAVLink dialect's and matplotlib's (``XDG_CACHE_HOME`` and ``MPLCONFIGDIR`` point into
a temporary folder for both runs). The target: the first run at most twice the second.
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


def _timed(cmd: list[str], **kw) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="hgam-first-run-") as tmp:
        tmp = Path(tmp)
        venv = tmp / "venv"
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
        subprocess.run([*pip, "--upgrade", "pip"], check=True, stdout=subprocess.DEVNULL)
        install_s = _timed([*pip, str(ROOT)])
        env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(tmp), "XDG_CACHE_HOME": str(tmp / "cache"),
               "MPLCONFIGDIR": str(tmp / "mpl")}
        work = tmp / "work"
        work.mkdir()
        sim = [str(venv / "bin" / "hgam-fly"), "sim", "--uavs", "2m1c"]
        first_s = _timed(sim, cwd=work, env=env)
        second_s = _timed(sim, cwd=work, env=env)
    result = {"install_s": round(install_s, 1), "first_s": round(first_s, 1), "second_s": round(second_s, 1),
              "first_over_second": round(first_s / second_s, 2), "target_first_over_second": 2.0}
    print(f"pip install . {install_s:.1f} s; first hgam-fly sim --uavs 2m1c {first_s:.1f} s, second {second_s:.1f} s "
          f"(first / second {first_s / second_s:.2f}, target <= 2)")
    if args.json:
        write_json(args.json, {**result, "run": {**provenance([]), "command": "python benchmarks/first_run.py"}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
