"""A world origin ([links] world_origin_lla) against the emulator: its vehicles' EKF origin is its home
(GPS_GLOBAL_ORIGIN, sent at start and on request as PX4 does), so a world origin at home changes
nothing and one 10 m east of home puts every vehicle 10 m further west (y - 10 m)."""

import json
import re
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.geodesy import GeoPoint, displaced
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import MavClient, emulator_config, running_emulator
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


def test_the_emulator_sends_its_ekf_origin_at_start_and_on_request_as_px4(tmp_path):
    """GPS_GLOBAL_ORIGIN once at start (PX4: when its EKF sets the origin) and on REQUEST_MESSAGE 49,
    at [emulator] home (W's origin: configs/emulator.toml's ground is z = 0); ESTIMATOR_STATUS on
    SET_MESSAGE_INTERVAL 230 with a converged EKF2's flags at rest (PX4 v1.16 on SIH: 0x3ff)."""
    cfg, ports = emulator_config(tmp_path, home_lat_deg=-33.8568, home_lon_deg=151.2153, home_alt_m=12.5)
    api = MavClient(ports["api_send"], ports["api_bind"])  # vehicle 1's API link, listening before the start
    try:
        with running_emulator(cfg):
            first = api.wait("GPS_GLOBAL_ORIGIN", 5.0)
            assert first is not None and (first.latitude, first.longitude, first.altitude) == (
                -338568000,
                1512153000,
                12500,
            )
            ack = api.command(1, mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
            assert ack is not None and ack.result == mavlink2.MAV_RESULT_ACCEPTED
            again = api.wait("GPS_GLOBAL_ORIGIN", 2.0)
            assert again is not None and again.latitude == first.latitude
            assert api.wait("ESTIMATOR_STATUS", 1.0) is None  # not streamed unless asked, as PX4's API link
            ack = api.command(1, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 5e5)
            assert ack is not None and ack.result == mavlink2.MAV_RESULT_ACCEPTED
            status = api.wait("ESTIMATOR_STATUS", 2.0)
            assert status is not None and status.flags == 0x3FF
    finally:
        api.close()
