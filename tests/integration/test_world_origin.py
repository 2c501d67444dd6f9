"""A world origin ([links] world_origin_lla) against the emulator: its vehicles' EKF origin is its home
(GPS_GLOBAL_ORIGIN, sent at start and on request as PX4 does), so a world origin at home changes
nothing and one 10 m east of home puts every vehicle 10 m further west (y - 10 m)."""

import json
import re
import subprocess
import sys

import pytest

from gcs.core.geodesy import GeoPoint, displaced
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config, running_emulator
from tests.integration.test_connect import links_section

pytestmark = pytest.mark.slow
HOME = GeoPoint(47.397742, 8.545594, 488.0)  # the emulator's default home_lat_deg, home_lon_deg, home_alt_m
STANDS = re.compile(r"preflight: sysid (\d) stands at y = (-?\d+\.\d+) m")


def catenary(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def origin(p: GeoPoint) -> str:
    return f"world_origin_lla = [{p.lat_deg!r}, {p.lon_deg!r}, {p.alt_m!r}]\n"


def test_a_world_origin_at_the_emulators_home_flies_the_mission_as_without(tmp_path):
    cfg, _ = emulator_config(tmp_path, extra="\n[links]\n" + origin(HOME), duration_s=10.0)
    out = tmp_path / "run"
    proc = catenary("-v", "launch", "--config", str(cfg), "--lockstep", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["failsafes"] == [] and summary["tracking"]["rms_pos_m"] < 0.02
    (line,) = [ln for ln in proc.stderr.splitlines() if "vehicle EKF origins from the world origin" in ln]
    assert line.endswith(", ".join(["(+0.000, +0.000, +0.000)"] * 4)), line  # logged once, all zero


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_a_world_origin_10_m_east_of_home_moves_every_vehicle_10_m_west(tmp_path, backend):
    """`connect` (preflight only) with a fence no vehicle stands in, so that each start is reported:
    with the world origin 10 m east of the emulator's home, every y is 10 m less than with it at home."""
    cfg, ports = emulator_config(tmp_path)
    fence = "\n[limits]\ngeofence_y_m = [30.0, 40.0]\n"
    starts = {}
    with running_emulator(cfg):
        for name, world in (("home", HOME), ("east", displaced(HOME, 0.0, 10.0, 0.0))):
            team = tmp_path / f"{name}.toml"
            section = links_section(ports) + f'backend = "{backend}"\n' + origin(world)
            team.write_text(cfg.read_text() + section + fence)
            check = catenary("connect", "--config", str(team))
            assert check.returncode == 1 and "preflight FAILED" in check.stdout, check.stdout + check.stderr[-1500:]
            starts[name] = {int(s): float(y) for s, y in STANDS.findall(check.stdout)}
            assert sorted(starts[name]) == [1, 2, 3, 4], check.stdout
    for sysid, y in starts["home"].items():
        # 1 cm: the printed 2 decimals, the vehicles' own motion on the ground
        assert starts["east"][sysid] == pytest.approx(y - 10.0, abs=0.015), (starts, sysid)
