"""Shared helpers for the YAML files we validate with pydantic (profiles, airframes, worlds).

Every such file is read, its lists turned into tuples (YAML has none; strict pydantic wants
them for fixed-length fields), validated, and a failure turned into one message that names the
file, each bad field's dotted path and what was wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError


def lists_to_tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(lists_to_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: lists_to_tuples(v) for k, v in value.items()}
    return value


def describe_validation_error(err: ValidationError, source: str, what: str) -> str:
    """``"<source>: the <what> is invalid (N problem(s)):"`` and a line per bad field."""
    lines = [f"{source}: the {what} is invalid ({err.error_count()} problem(s)):"]
    for problem in err.errors():
        loc = ".".join(str(p) for p in problem["loc"]) or "<top level>"
        kind = problem["type"]
        if kind == "extra_forbidden":
            msg = "unknown field; remove it or check its spelling"
        elif kind == "missing":
            msg = "required field is missing"
        else:
            msg = problem["msg"]
            if "input" in problem and kind not in ("model_type", "dict_type"):
                msg += f" (got {problem['input']!r})"
        lines.append(f"  - field '{loc}': {msg}")
    return "\n".join(lines)


def read_yaml_mapping(path: Path, error: type[Exception], what: str) -> dict:
    """The YAML mapping in ``path``; ``error("<path>: ...")`` if it is not YAML or not a mapping."""
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise error(f"{path}: is not valid YAML ({err}).") from None
    if not isinstance(raw, dict):
        raise error(f"{path}: a {what} is a YAML mapping of fields, got {type(raw).__name__}.")
    return raw
