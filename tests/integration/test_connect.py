"""Preflight and `catenary connect` (the GCS for real PX4), against the emulator standing in for the team."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config, free_port_base, running_emulator

pytestmark = pytest.mark.slow
# Short phases the vehicles can still fly within their thrust (preflight refuses a 0.5 s lift of 0.4 m).
SHORT = (
    "\n[mission]\n"
    + "\n".join(
        f"{k} = {v}"
        for k, v in (
            ("stream_s", 0.5),
            ("slack_s", 0.5),
            ("ramp_s", 0.5),
            ("lift_s", 1.0),
            ("transfer_s", 2.0),
            ("track_s", 0.5),
            ("return_s", 2.0),
            ("set_down_s", 1.0),
            ("release_s", 0.5),
        )
    )
    + "\nconnect_timeout_s = 2.0\n"
)


def catenary(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def links_section(ports, sysids=(1, 2, 3, 4)):
    urls = ", ".join(f'"udpin:127.0.0.1:{ports["api_send"] + i}"' for i in range(4))
    mocap_url = f"udpin:127.0.0.1:{ports['mocap_send']}"
    return f'\n[links]\nvehicle_urls = [{urls}]\nsysids = {list(sysids)}\nmocap_url = "{mocap_url}"\n'


@pytest.mark.parametrize(
    "extra, expected",
    [
        (
            "\n[links]\nsysids = [1, 2, 3, 9]\n[mission]\nconnect_timeout_s = 2.0\n",
            "no heartbeat from sysid 9 within 2 s",
        ),
        ("\n[limits]\ngeofence_y_m = [-1.1, 1.1]\n", "the planned vehicle 1 path leaves the geofence"),
        ("\n[mission]\nmin_battery_pct = 95.0\nconnect_timeout_s = 2.0\n", "sysid 1: battery 90 % < 95 %"),
    ],
)
def test_launch_refuses_to_fly_when_preflight_fails(tmp_path, extra, expected):
    cfg, _ = emulator_config(tmp_path, extra=extra)
    out = tmp_path / "run"
    proc = catenary("launch", "--config", str(cfg), "--lockstep", "--out", str(out))
    assert proc.returncode == 1 and expected in proc.stdout, proc.stdout + proc.stderr[-1500:]
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["preflight_passed"] and [p["name"] for p in summary["phases"]] == ["preflight", "done"]
    assert all(not v["armed"] for v in summary["emulator"]["vehicles"])  # nothing was armed


def test_connect_checks_then_dry_runs_without_touching_the_vehicles(tmp_path):
    cfg, ports = emulator_config(tmp_path, extra=SHORT)
    gcs_cfg = tmp_path / "team.toml"
    gcs_cfg.write_text(cfg.read_text() + links_section(ports))
    truth = tmp_path / "truth.json"
    with running_emulator(cfg, "--report", str(truth)):
        check = catenary("connect", "--config", str(gcs_cfg))
        assert check.returncode == 0 and "preflight passed" in check.stdout, check.stdout + check.stderr[-1500:]
        dry = catenary("connect", "--config", str(gcs_cfg), "--dry-run", "--out", str(tmp_path / "dry"))
        assert dry.returncode == 0, dry.stdout + dry.stderr[-1500:]
        both = catenary("connect", "--config", str(gcs_cfg), "--dry-run", "--arm")
        assert both.returncode == 2 and "exclude each other" in both.stderr
    summary = json.loads((tmp_path / "dry/summary.json").read_text())
    assert summary["dry_run"] and summary["failsafes"] == [] and summary["phases"][-1]["name"] == "done"
    assert not summary["completed"] and summary["cause"].startswith("dry run: ")  # nothing was carried
    rows = (tmp_path / "dry/mission.csv").read_text().splitlines()
    assert len(rows) > 100  # setpoints were computed every tick from live state ...
    world = json.loads(truth.read_text())
    # ... but none was sent and nothing was commanded: never armed, never out of the power-on mode.
    assert not any(e["text"] in ("armed",) or e["text"].startswith("mode ") for e in world["events"]), world["events"]


def test_the_two_terminal_rehearsal_flies_the_mission(tmp_path):
    """`catenary emulate` in one terminal, `catenary connect --config <the same> --arm` in another:
    with no [links] vehicle_urls, connect takes the emulator's ports and flies; the emulator's truth
    says the box was carried (lifted, set down level, no slip) and everyone landed."""
    cfg, ports = emulator_config(tmp_path, extra=SHORT)
    truth, out = tmp_path / "truth.json", tmp_path / "run"
    with running_emulator(cfg, "--report", str(truth)):
        fly = catenary("connect", "--config", str(cfg), "--arm", "--out", str(out), timeout=180)
    assert f"udpin:127.0.0.1:{ports['api_send']}" in fly.stdout, fly.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert fly.returncode == 0 and summary["completed"], fly.stdout[-1500:] + fly.stderr[-1500:]
    world = json.loads(truth.read_text())
    assert world["slips"] == 0 and abs(world["box"]["theta_rad"]) < 0.01 and world["box"]["z_m"] < 0.85
    assert all(v["landed"] and not v["armed"] for v in world["vehicles"])
    assert any(e["text"] == "armed" for e in world["events"])


def test_the_real_px4_template_is_valid_and_fails_preflight_cleanly_with_no_vehicles(tmp_path):
    cfg, base = tmp_path / "real.toml", free_port_base()
    text = (ROOT / "configs/px4_real.toml").read_text()
    for n in range(4):
        text = text.replace(f"udpin:0.0.0.0:1454{n}", f"udpin:127.0.0.1:{base + n}")
    cfg.write_text(
        text.replace("udpin:0.0.0.0:14570", f"udpin:127.0.0.1:{base + 10}").replace(
            "[mission]", "[mission]\nconnect_timeout_s = 1.0"
        )
    )
    proc = catenary("connect", "--config", str(cfg))
    assert proc.returncode == 1 and "no heartbeat from sysid 1, 2, 3, 4 within 1 s" in proc.stdout, (
        proc.stdout + proc.stderr
    )
