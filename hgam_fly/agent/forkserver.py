"""The agents' fork server: ``python -m hgam_fly.agent.forkserver``, started by
:class:`hgam_fly.agent.launcher.AgentLauncher`, never by hand.

It imports :mod:`hgam_fly.agent.preload` once (a clean interpreter: no threads, no numba
parallel pool, no torch, so forking it is safe), prints ``ready``, then serves one JSON line per
request on stdin, ``{"argv": [...], "log": PATH}``: it forks an agent process (stderr to
``PATH``, stdin and stdout to /dev/null, default SIGINT and SIGCHLD handling, then
``hgam_fly.agent.__main__.main(argv)``; its return value is the exit status) and answers
``{"pid": PID}``. It reaps its children and reports each as ``{"exit": PID, "code": CODE}``
(``CODE`` minus the signal for a killed one, as :class:`subprocess.Popen` does). End of stdin
(the process that started it is gone) ends the server; running agents are left to finish
their missions (they stop on a silent link).
"""

from __future__ import annotations

import json
import os
import select
import signal
import sys


def _child(argv: list[str], log_path: str) -> None:
    """In the forked agent: redirect (over the server's pipes on fds 0 and 1), reset signals,
    run the agent, exit with its status."""
    code = 1
    try:
        fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 2)
        os.close(fd)
        null = os.open(os.devnull, os.O_RDWR)
        os.dup2(null, 0)
        os.dup2(null, 1)
        os.close(null)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        from hgam_fly.agent.__main__ import main

        code = main(argv)
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else 1
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stderr.flush()
        finally:
            os._exit(code)


def _reap(out) -> None:
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        out.write(json.dumps({"exit": pid, "code": os.waitstatus_to_exitcode(status)}) + "\n")
        out.flush()


def serve() -> None:
    # Ctrl-C reaches the whole process group: the agents stop on it (their own handlers), the
    # server goes on until the process that started it closes its stdin.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import hgam_fly.agent.preload  # noqa: F401  (the whole point: imported once, before forking)

    stdin, out = sys.stdin.buffer, sys.stdout
    out.write("ready\n")
    out.flush()
    buf = b""
    while True:
        readable, _, _ = select.select([stdin], [], [], 0.05)
        _reap(out)
        if not readable:
            continue
        chunk = os.read(stdin.fileno(), 65536)
        if not chunk:
            return                      # the launcher's process is gone
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            request = json.loads(line)
            sys.stderr.flush()
            out.flush()
            pid = os.fork()
            if pid == 0:
                _child([str(a) for a in request["argv"]], str(request["log"]))
            out.write(json.dumps({"pid": pid}) + "\n")
            out.flush()


if __name__ == "__main__":
    try:
        serve()
    except BrokenPipeError:
        os._exit(0)     # the process that started it is gone (it failed or ended while we started)
