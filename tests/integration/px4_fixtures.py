"""What the PX4 SITL tests share: finding the tree, and the PX4 processes a test started."""

import os
from pathlib import Path

from gcs.flight.px4_sitl import SitlError, resolve_sitl_dir


def sitl_dir() -> Path | None:
    """The PX4 SITL tree the CLI would use, or None when there is none."""
    try:
        return resolve_sitl_dir(None)
    except SitlError:
        return None


def px4_pids_under(folder: Path) -> list[int]:
    """PX4 processes whose working directory is in ``folder`` (ours, whatever happened to the launcher)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if Path(os.readlink(entry / "cwd")).is_relative_to(folder):
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids
