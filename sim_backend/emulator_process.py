"""`catenary emulate` as a child process: started, awaited until its ports are bound, stopped; and
unable to outlive its parent, however the parent ends (``kill -9`` included).

Two mechanisms, because either alone has a gap: on Linux the child asks the kernel for SIGTERM when
its parent dies (``prctl(PR_SET_PDEATHSIG)``, which fires on SIGKILL too); everywhere, the child
watches a pipe on its stdin whose only writer is the parent, and stops on end of file (the kernel
closes the parent's end when the parent goes). The parent passes its pid in ``CATENARY_PARENT_PID``
so the child can tell the parent died before it was watching.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import logging
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Callable

READY = "emulating 4 PX4 vehicles"
PARENT_ENV = "CATENARY_PARENT_PID"
_PR_SET_PDEATHSIG = 1

log = logging.getLogger("catenary.emulator")


class EmulatorDidNotStart(RuntimeError):
    pass


@contextlib.contextmanager
def emulator_process(
    *args: str, ready: str = READY, cwd: Path | None = None, lines: int = 400, pass_warnings: bool = False
):
    """Run the world (``catenary emulate ARGS``, or ``catenary px4 --physics catenary ...``) for the
    duration of a ``with`` block; yields the Popen once it printed ``ready`` (within ``lines`` lines).
    ``pass_warnings``: its WARNING and ERROR lines after that are logged here (e.g. "fell behind real
    time"), the rest of its output is read and dropped.

    Start it from a thread that lives as long as the block (the main thread): Linux's parent-death
    signal follows the thread that started the child."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", *args],
        cwd=cwd,
        stdin=subprocess.PIPE,  # never written: its end of file tells the child we are gone
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # the operator's Ctrl-C is for the GCS, not the world
        env={**os.environ, PARENT_ENV: str(os.getpid())},
    )
    try:
        seen = []
        for _ in range(lines):  # it prints its ready line once every port is bound (logs may come first)
            line = proc.stdout.readline()
            seen.append(line)
            if ready in line or not line:
                break
        if ready not in seen[-1]:
            rest = proc.stdout.read() if proc.poll() is not None else ""
            raise EmulatorDidNotStart(("".join(seen) + rest).strip().splitlines()[-1] if seen else "no output")
        # Keep reading its output so a chatty emulator never blocks on a full pipe.
        threading.Thread(target=_drain, args=(proc.stdout, pass_warnings), daemon=True).start()
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        if proc.stdin is not None:
            proc.stdin.close()


def _drain(stream, pass_warnings: bool) -> None:
    for line in stream:
        if pass_warnings and line.startswith(("WARNING", "ERROR")):
            log.warning("world: %s", line.rstrip())


def watch_parent(stop: Callable[[], None]) -> bool:
    """In the emulator, when started by ``emulator_process``: call ``stop`` once the parent is gone.

    Call it on the running event loop once SIGTERM is handled, by a handler that outlives the loop
    (the parent-death signal is SIGTERM, and may come after the pipe's end of file).
    Returns False when not started by ``emulator_process`` (nothing to watch)."""
    pid = os.environ.pop(PARENT_ENV, None)
    if pid is None:
        return False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
                log.warning("prctl(PR_SET_PDEATHSIG): errno %d; watching stdin only", ctypes.get_errno())
        except (OSError, AttributeError) as exc:
            log.warning("no parent-death signal (%s); watching stdin only", exc)
    if os.getppid() != int(pid):  # the parent died before the signal was armed
        log.warning("parent %s is gone: stopping", pid)
        stop()
        return True
    loop, fd = asyncio.get_running_loop(), sys.stdin.fileno()

    def readable() -> None:
        try:
            data = os.read(fd, 4096)
        except OSError:
            data = b""
        if not data:
            loop.remove_reader(fd)
            log.warning("parent %s is gone (its pipe closed): stopping", pid)
            stop()

    loop.add_reader(fd, readable)
    return True
