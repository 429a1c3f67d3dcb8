"""The hgam MAVLink dialect: ``hgam.xml`` (here) generated into Python with pymavlink's mavgen.

    mavlink = load_dialect()            # common.xml + hgam.xml, generated on first use
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

Only the XML lives in the repository. The Python module is generated, on first use, from
``hgam.xml`` and the ``common.xml`` / ``standard.xml`` / ``minimal.xml`` that the installed
pymavlink ships (so common matches the pymavlink doing the framing), into a cache directory:
``$HGAM_FLY_CACHE/mavlink`` or ``$XDG_CACHE_HOME/hgam-fly/mavlink`` (default
``~/.cache/hgam-fly/mavlink``). The file name carries a hash of the four XML files and the
pymavlink version, so editing the XML or upgrading pymavlink regenerates it; a stale module is
never loaded. Generation takes a few seconds once. Why not commit the module: it is ~1 MB of
generated code that must match the pymavlink beside it, and a reviewer should read the XML.

``python -m hgam_fly.link.dialect`` generates (if needed) and prints the module's path, e.g. to
hand it to tools: ``mavlogdump.py`` only knows pymavlink's own dialects, and shows our messages
as unknown ones (their ids are free in every shipped dialect, so nothing is misdecoded).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import marshal
import os
import sys
import tempfile
from functools import lru_cache
from pathlib import Path
from types import ModuleType

from hgam_fly.errors import DialectError

DIALECT_XML = Path(__file__).with_name("hgam.xml")
_INCLUDED = ("common.xml", "standard.xml", "minimal.xml")
MODULE_NAME = "hgam_fly_mavlink_hgam"


def _pymavlink_dialect_dir() -> Path:
    try:
        import pymavlink
    except ImportError as err:  # pragma: no cover - pymavlink is a dependency of the sim extra
        raise DialectError(
            "pymavlink is not installed; the simulator's MAVLink side needs it: pip install 'hgam-fly[sim]'."
        ) from err
    return Path(pymavlink.__file__).parent / "dialects" / "v20"


def _pymavlink_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pymavlink")
    except PackageNotFoundError:  # pragma: no cover
        return "unknown"


def cache_dir() -> Path:
    """Where generated dialect modules are kept (created on demand)."""
    if os.environ.get("HGAM_FLY_CACHE"):
        return Path(os.environ["HGAM_FLY_CACHE"]) / "mavlink"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hgam-fly" / "mavlink"


def source_files(xml: Path = DIALECT_XML) -> list[Path]:
    """The XML files the module is generated from: ours, then the included ones from pymavlink."""
    shipped = _pymavlink_dialect_dir()
    files = [xml] + [shipped / name for name in _INCLUDED]
    for f in files:
        if not f.is_file():
            raise DialectError(f"{f}: dialect source file not found; reinstall pymavlink or restore {xml.name}.")
    return files


def dialect_hash(xml: Path = DIALECT_XML) -> str:
    """Hash of the dialect sources and the pymavlink version: the generated module's identity."""
    h = hashlib.sha256(_pymavlink_version().encode())
    for f in source_files(xml):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def generate(out_py: Path, xml: Path = DIALECT_XML) -> Path:
    """Run mavgen (MAVLink 2, Python 3, with schema validation) on ``xml`` and write ``out_py``."""
    from pymavlink.generator import mavgen

    out_py = Path(out_py)
    out_py.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hgam-mavgen-") as tmp:
        # mavgen resolves <include> next to the including file: put the shipped includes beside ours.
        work = Path(tmp)
        for f in source_files(xml):
            (work / f.name).write_bytes(f.read_bytes())
        target = work / "hgam.py"
        opts = mavgen.Opts(str(target), wire_protocol="2.0", language="Python3", validate=True)
        chatter = io.StringIO()
        try:
            with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
                ok = mavgen.mavgen(opts, [str(work / xml.name)])
        except SystemExit:  # mavgen exits on a schema violation
            ok = False
        except Exception as err:  # e.g. lxml's XMLSyntaxError on malformed XML
            print(f"{type(err).__name__}: {err}", file=chatter)
            ok = False
        if not ok or not target.is_file():
            tail = "\n".join(chatter.getvalue().strip().splitlines()[-8:])
            raise DialectError(f"{xml}: mavgen could not generate the dialect; its output ends with:\n{tail}")
        partial = out_py.with_suffix(f".tmp{os.getpid()}")
        partial.write_bytes(target.read_bytes())
        os.replace(partial, out_py)  # atomic: a concurrent reader sees the old file or the new one
    return out_py


def module_path(xml: Path = DIALECT_XML) -> Path:
    """Path of the generated module for the current sources, generating it if missing."""
    path = cache_dir() / f"hgam_{dialect_hash(xml)}.py"
    if not path.is_file():
        try:
            generate(path, xml)
        except OSError:
            # An unwritable cache (read-only home on a companion computer) must not stop a flight.
            path = Path(tempfile.gettempdir()) / "hgam-fly-mavlink" / path.name
            if not path.is_file():
                generate(path, xml)
    return path


def dialect_ready(xml: Path = DIALECT_XML) -> bool:
    """Whether the cache holds the generated module and its compiled code: loading it is then a
    read, where making it costs about a second (mavgen, then compiling the module)."""
    path = cache_dir() / f"hgam_{dialect_hash(xml)}.py"
    return path.is_file() and _code_path(path).is_file()


def _code_path(path: Path) -> Path:
    return path.with_name(f"{path.stem}.{sys.implementation.cache_tag}.code")


def _code(path: Path):
    """The module's compiled code, kept beside it (``<name>.<cache tag>.code``, marshal) and
    reused while the source's size and mtime match. Python's own ``__pycache__`` is skipped
    when PYTHONDONTWRITEBYTECODE is set, and compiling this ~1.8 MB module costs ~0.5 s in every
    process that loads it (each agent, the simulator)."""
    st = path.stat()
    stamp = f"{st.st_size}:{st.st_mtime_ns}\n".encode()
    cached = _code_path(path)
    try:
        blob = cached.read_bytes()
        if blob.startswith(stamp):
            return marshal.loads(blob[len(stamp):])
    except (OSError, ValueError, EOFError, TypeError):
        pass
    code = compile(path.read_bytes(), str(path), "exec", dont_inherit=True)
    try:
        partial = cached.with_suffix(f".tmp{os.getpid()}")
        partial.write_bytes(stamp + marshal.dumps(code))
        os.replace(partial, cached)   # atomic: a concurrent reader sees the old file or the new one
    except OSError:
        pass                          # an unwritable cache costs the compile, nothing else
    return code


@lru_cache(maxsize=1)
def load_dialect() -> ModuleType:
    """The generated common + hgam dialect module (pymavlink's ``MAVLink`` class and messages)."""
    path = module_path()
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    if spec is None or spec.loader is None:  # pragma: no cover
        raise DialectError(f"{path}: cannot be imported as a Python module; delete it to regenerate.")
    module = importlib.util.module_from_spec(spec)
    sys.modules[MODULE_NAME] = module
    try:
        exec(_code(path), module.__dict__)
    except Exception as err:
        sys.modules.pop(MODULE_NAME, None)
        raise DialectError(f"{path}: the generated dialect does not import ({err}); delete it to regenerate.") from err
    return module


if __name__ == "__main__":
    print(module_path())
