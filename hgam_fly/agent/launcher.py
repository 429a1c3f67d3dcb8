"""Starting the agent processes of :func:`hgam_fly.sim.team.fly_mission`.

    launcher = AgentLauncher()                       # "fork" on Linux, else "spawn"
    proc = launcher.start(argv, log_path)            # Popen-like: pid, poll(), send_signal(), kill(), wait()

Every agent is its own OS process either way, running ``python -m hgam_fly.agent ARGV``'s
``main``. What differs is the start-up:

- ``spawn``: a fresh interpreter per agent. Each imports numpy, numba, pydantic, pymavlink's
  dialect and CasADi, and sets numba up on its first call:
  ~2-3 s of CPU per agent, three agents sharing two cores before a mission can start.
- ``fork`` (the default where the OS has fork): one fork server per process
  (:mod:`hgam_fly.agent.forkserver`, a fresh interpreter started once with
  ``NUMBA_NUM_THREADS=1`` and ``OMP_NUM_THREADS=1``) has imported :mod:`hgam_fly.agent.preload`
  (those modules, numba's first-call set-up, the shipped actors' compiled kernels), and every
  agent is forked from it: ~0.3 s per agent. It exits with the process that started it.

``spawn`` is used when ``python`` names another interpreter or a wrapper (a profiler, a
different virtual environment), since a fork runs this interpreter's code.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def module_command(python: str, module: str) -> list[str]:
    """``python -m module``, importing the same ``hgam_fly`` as this process when ``python`` is
    this interpreter: ``-m`` puts the working directory first on the path, so from inside a
    checkout a child would import the checkout's copy while this process runs the installed one
    (two sources: numba's disk cache, keyed by the source file, would not be shared)."""
    if Path(python) != Path(sys.executable):
        return [python, "-m", module]
    root = str(Path(__file__).resolve().parents[2])
    code = f"import runpy, sys; sys.path.insert(0, {root!r}); runpy.run_module({module!r}, run_name='__main__')"
    return [python, "-c", code]
SERVER_START_TIMEOUT_S = 120.0


class ForkServer:
    """The running ``python -m hgam_fly.agent.forkserver`` and what it reported (thread-safe)."""

    def __init__(self, python: str):
        self.proc = subprocess.Popen(module_command(python, "hgam_fly.agent.forkserver"), stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=dict(os.environ, **_ENV), bufsize=0)
        self._cond = threading.Condition()
        self._pids: list[int] = []           # answers to fork requests, in order
        self.codes: dict[int, int] = {}      # exit status of each agent that ended
        self._ready = False
        self._lock = threading.Lock()        # one request at a time
        threading.Thread(target=self._read, name="hgam-forkserver", daemon=True).start()

    def _wait_ready(self) -> None:
        """Until the server has loaded the preload (it starts in the background meanwhile)."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._ready or self.proc.poll() is not None, SERVER_START_TIMEOUT_S):
                raise OSError(f"the agents' fork server did not start within {SERVER_START_TIMEOUT_S} s")
        if not self._ready:
            raise OSError(f"the agents' fork server exited with status {self.proc.returncode} while starting")

    def _read(self) -> None:
        for line in self.proc.stdout:
            text = line.decode(errors="replace").strip()
            with self._cond:
                if text == "ready":
                    self._ready = True
                elif text.startswith("{"):
                    msg = json.loads(text)
                    if "pid" in msg:
                        self._pids.append(int(msg["pid"]))
                    elif "exit" in msg:
                        self.codes[int(msg["exit"])] = int(msg["code"])
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def fork(self, argv: list[str], log_path: Path) -> int:
        self._wait_ready()
        with self._lock, self._cond:
            before = len(self._pids)
            self.proc.stdin.write((json.dumps({"argv": list(argv), "log": str(log_path)}) + "\n").encode())
            self.proc.stdin.flush()
            if not self._cond.wait_for(lambda: len(self._pids) > before or not self.alive, 30.0):
                raise OSError("the agents' fork server did not answer a fork request within 30 s")
            if len(self._pids) <= before:
                raise OSError(f"the agents' fork server exited with status {self.proc.returncode}")
            return self._pids[before]

    def wait_exit(self, pid: int, timeout: float | None) -> int | None:
        with self._cond:
            self._cond.wait_for(lambda: pid in self.codes or not self.alive, timeout)
            return self.codes.get(pid)


_server: ForkServer | None = None
_server_lock = threading.Lock()


def _fork_server(python: str) -> ForkServer:
    global _server
    with _server_lock:
        if _server is None or not _server.alive:
            _server = ForkServer(python)
        return _server


class ForkedAgent:
    """A forked agent process with the part of :class:`subprocess.Popen` the team runner uses."""

    def __init__(self, server: ForkServer, pid: int):
        self._server = server
        self.pid = pid

    @property
    def returncode(self) -> int | None:
        """The exit status, or minus the signal that ended it; None while it runs."""
        return self._server.codes.get(self.pid)

    def poll(self) -> int | None:
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, signum)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def wait(self, timeout: float | None = None) -> int:
        code = self._server.wait_exit(self.pid, timeout)
        if code is None:
            raise subprocess.TimeoutExpired(f"agent process {self.pid}", timeout)
        return code


class AgentLauncher:
    """Starts agent processes (see the module docstring); ``mode`` "fork", "spawn" or None (fork
    where possible); ``python`` the interpreter (default: this one)."""

    def __init__(self, mode: str | None = None, python: str | None = None):
        python = python or sys.executable
        if mode is None:
            mode = "fork" if hasattr(os, "fork") and Path(python) == Path(sys.executable) else "spawn"
        if mode not in ("fork", "spawn"):
            raise ValueError(f"agent launch mode must be 'fork' or 'spawn', got {mode!r}.")
        self.mode = mode
        self.python = python

    def prepare(self) -> None:
        """Start the fork server now, without waiting for it (fork mode; :meth:`start` waits)."""
        if self.mode == "fork":
            _fork_server(self.python)

    def start(self, argv: list[str], log_path: Path) -> subprocess.Popen | ForkedAgent:
        """One agent process running ``python -m hgam_fly.agent *argv``, its stderr in
        ``log_path``."""
        if self.mode == "spawn":
            with open(log_path, "wb") as log:
                return subprocess.Popen([*module_command(self.python, "hgam_fly.agent"), *argv],
                                        stdin=subprocess.DEVNULL,
                                        stdout=subprocess.DEVNULL, stderr=log, env=dict(os.environ, **_ENV))
        server = _fork_server(self.python)
        return ForkedAgent(server, server.fork(argv, log_path))

    @staticmethod
    def server_pid() -> int | None:
        """The fork server's process id, if one runs (a child of this process)."""
        return _server.proc.pid if _server is not None and _server.alive else None
