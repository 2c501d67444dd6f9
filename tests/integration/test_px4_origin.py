"""The GCS's world origin and estimator check against four real PX4 v1.16 SITL instances (SIH, GPS).

Each SIH vehicle's EKF2 sets its origin at its first GPS fix near SIH's home (SIH_LOC_LAT0/LON0/H0):
preflight requests it (GPS_GLOBAL_ORIGIN), judges EKF2's health on SYS_STATUS and ESTIMATOR_STATUS,
and places each start in the world frame by its origin's offset. Uses PX4 instances 0-3 through
test_px4_sitl's fixture (fixed ports, one group at a time; skipped without a PX4 SITL tree).
"""

import re
import subprocess
import sys
import time

import pytest

from gcs.core.geodesy import GeoPoint, displaced
from tests.conftest import ROOT
from tests.integration.test_px4_sitl import CONFIG, px4_team  # noqa: F401  (the fixture)

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("px4_team")]
SIH_HOME = GeoPoint(47.397742, 8.545594, 489.4)  # PX4 v1.16 SIH's SIH_LOC_LAT0, SIH_LOC_LON0, SIH_LOC_H0
STANDS = re.compile(r"preflight: sysid (\d) stands at y = (-?\d+\.\d+) m, z = (-?\d+\.\d+) m")


def team_config(tmp_path, world: GeoPoint, fence_y: str | None = None):
    """configs/px4_sitl.toml with the world origin instead of the ground height (they exclude each other)."""
    text = CONFIG.read_text()
    ground = next(ln for ln in text.splitlines() if ln.startswith("vehicle_ground_z_m"))
    text = text.replace(ground, f"world_origin_lla = [{world.lat_deg!r}, {world.lon_deg!r}, {world.alt_m!r}]")
    if fence_y is not None:
        text = re.sub(r"(?m)^geofence_y_m = .*$", f"geofence_y_m = {fence_y}", text)
    path = tmp_path / f"team-{len(list(tmp_path.glob('team-*')))}.toml"
    path.write_text(text)
    return path


def connect(config, timeout=40):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "connect", "--config", str(config)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def test_px4_ekf_origins_place_the_team_in_the_world_frame(tmp_path):
    t = time.monotonic()
    check = connect(team_config(tmp_path, SIH_HOME))
    preflight_s = time.monotonic() - t
    # Passed: each EKF2 healthy (SYS_STATUS and ESTIMATOR_STATUS) and its origin received.
    assert check.returncode == 0 and "preflight passed" in check.stdout, check.stdout + check.stderr[-2000:]
    # Every start reported (a fence nobody stands in), with the world origin at SIH's home and 10 m east.
    starts = {}
    for name, world in (("home", SIH_HOME), ("east", displaced(SIH_HOME, 0.0, 10.0, 0.0))):
        proc = connect(team_config(tmp_path, world, fence_y="[30.0, 40.0]"))
        assert proc.returncode == 1, proc.stdout + proc.stderr[-2000:]
        starts[name] = {int(s): (float(y), float(z)) for s, y, z in STANDS.findall(proc.stdout)}
        assert sorted(starts[name]) == [1, 2, 3, 4], proc.stdout
    for sysid, (y, z) in starts["home"].items():
        # SIH's four vehicles stand at its home: each EKF's origin is its first GPS fix there (noise:
        # decimetres), and its local position about it.
        assert abs(y) < 1.0 and abs(z) < 1.0, starts
        # EKF2 moves its estimate on the ground by centimetres between the two checks.
        assert starts["east"][sysid][0] == pytest.approx(y - 10.0, abs=0.2), (starts, sysid)
    print(f"PX4 x4: preflight with EKF origins {preflight_s:.1f} s; starts {starts}")
