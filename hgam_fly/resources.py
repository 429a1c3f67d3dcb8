"""Where the shipped defaults live: mission profiles, policies and airframes.

In a checkout (or an editable install) they sit at the top of the repository; a wheel carries
copies under ``hgam_fly/_shipped/`` (see ``pyproject.toml``). Both places are searched, the
installed copy first, so ``pip install .`` and a checkout behave the same.
"""

from __future__ import annotations

from pathlib import Path

from hgam_fly.errors import ResourceNotFoundError

_PACKAGE_DIR = Path(__file__).resolve().parent
_SEARCH_ROOTS = (_PACKAGE_DIR / "_shipped", _PACKAGE_DIR.parent)

KINDS = ("mission_profiles", "policies", "sim")


def resource_dir(kind: str) -> Path:
    """The folder holding the shipped resources of one kind (``mission_profiles``, ...)."""
    if kind not in KINDS:
        raise ValueError(f"unknown resource kind {kind!r}; expected one of {KINDS}")
    for root in _SEARCH_ROOTS:
        candidate = root / kind
        if candidate.is_dir():
            return candidate
    searched = ", ".join(str(root / kind) for root in _SEARCH_ROOTS)
    raise ResourceNotFoundError(
        f"The shipped {kind} folder was not found (searched {searched}). Reinstall hgam-fly "
        "with `pip install .` from a full checkout."
    )


def shipped_profiles() -> list[str]:
    """Names of the shipped mission profiles, sorted."""
    return sorted(p.stem for p in resource_dir("mission_profiles").glob("*.yaml"))
