"""`catenary emulate` as a child process: started, awaited until its ports are bound, stopped."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
from pathlib import Path

READY = "emulating 4 PX4 vehicles"


class EmulatorDidNotStart(RuntimeError):
    pass


@contextlib.contextmanager
def emulator_process(config: Path, *args: str, cwd: Path | None = None):
    """Run the emulator for the duration of a ``with`` block; yields the Popen once it is ready."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "emulate", "--config", str(config), *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )  # the operator's Ctrl-C is for the GCS, not the world
    try:
        seen = []
        for _ in range(20):  # it prints its ready line once every port is bound (logs may come first)
            line = proc.stdout.readline()
            seen.append(line)
            if READY in line or not line:
                break
        if READY not in seen[-1]:
            rest = proc.stdout.read() if proc.poll() is not None else ""
            raise EmulatorDidNotStart(("".join(seen) + rest).strip().splitlines()[-1] if seen else "no output")
        # Keep reading its output so a chatty emulator never blocks on a full pipe.
        threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
