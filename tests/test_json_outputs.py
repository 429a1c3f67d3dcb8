"""Every JSON file the commands write is strict JSON: ``null`` for an undefined figure, never NaN."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np
import pytest

import hgam_fly
from hgam_fly.cli import main
from hgam_fly.jsonio import dumps, strict, write_json

# Internal process messages and a profile fingerprint: never a file a user reads.
INTERNAL = {"agent/forkserver.py", "agent/launcher.py", "bench/env_bench.py", "runtime/actors.py"}


def strict_load(path: Path):
    def refuse(constant: str):
        raise ValueError(f"{path}: {constant} is not JSON")

    return json.loads(Path(path).read_text(), parse_constant=refuse)


def test_undefined_figures_are_null_and_numpy_values_plain():
    obj = {"D": {"mean": math.nan, "ci95": float("inf")}, "x": np.float32(1.5), "n": np.int64(3),
           "ok": np.bool_(True), "arr": np.array([1.0, np.nan]), "t": (1, 2)}
    assert strict(obj) == {"D": {"mean": None, "ci95": None}, "x": 1.5, "n": 3, "ok": True,
                           "arr": [1.0, None], "t": [1, 2]}
    assert json.loads(dumps(obj))["D"] == {"mean": None, "ci95": None}


def test_write_json_replaces_the_file_whole(tmp_path):
    path = tmp_path / "sub" / "out.json"
    write_json(path, {"a": 1})
    write_json(path, {"a": math.nan})
    assert strict_load(path) == {"a": None} and [p.name for p in path.parent.iterdir()] == ["out.json"]


def test_no_module_writes_json_but_through_the_strict_writer():
    package = Path(hgam_fly.__file__).parent
    offenders = []
    for path in package.rglob("*.py"):
        rel = path.relative_to(package).as_posix()
        if rel == "jsonio.py" or rel in INTERNAL or "_shipped" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr in ("dump", "dumps")
                    and isinstance(node.value, ast.Name) and node.value.id == "json"):
                offenders.append(f"{rel}:{node.lineno}")
    assert offenders == []


def test_eval_of_a_team_without_a_charger_writes_d_as_null(tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert main(["eval", "--uavs", "2m0c", "--policy", "greedy", "--episodes", "2", "--json", str(out)]) == 0
    payload = strict_load(out)
    assert payload["team"] == "2m0c"
    assert payload["results"]["greedy"]["D"] == {"mean": None, "ci95": None}
    assert 0.0 <= payload["results"]["greedy"]["C"]["mean"] <= 1.0
    assert "n/a" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["bench", "env", "--num-envs", "4", "--steps", "3", "--no-vmas"],
    ["bench", "safety", "--episodes", "2", "--batch", "2", "--motion", "kinematic"],
    ["bench", "learner", "--algo", "hgam", "--batch", "8", "--updates", "2"],
])
def test_bench_json_is_strict(tmp_path, argv):
    out = tmp_path / "bench.json"
    assert main([*argv, "--json", str(out)]) == 0
    assert strict_load(out)
