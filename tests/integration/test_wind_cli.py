"""Wind through the CLI: `simulate --plant full` with a gust in [[events]] reports its peak and
recovery; the emulator's wind world event with a duration blows and stops over MAVLink too."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow


def catenary(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_simulate_full_reports_the_gusts_peak_and_recovery(tmp_path):
    text = (ROOT / "configs/full_gust.toml").read_text()
    text = text.replace("duration_s = 30.0", "duration_s = 16.0", 1).replace("[10.0, 30.0]", "[10.0, 16.0]")
    text = text[: text.index('[[runs]]\nname = "nonadaptive"')] + text[text.index("[[events]]") :]  # one run
    cfg = tmp_path / "gust.toml"
    cfg.write_text(text)
    out = tmp_path / "sim"
    proc = catenary("simulate", "--plant", "full", "--config", str(cfg), "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = json.loads((out / "summary.json").read_text())["runs"][0]
    m = run["metrics"]
    assert m["disturbance_s"] == [10.0, 12.0] and m["slip_events"] == 0
    assert 0.01 < m["peak_pos_err_after_disturbance_m"] < 0.2  # the gust is felt, the box is held
    assert "recovery_time_5mm_s" in m and "recovery_time_theta_0p5deg_s" in m
    winds = [(round(e["t_s"], 3), e["text"]) for e in run["events"] if e["text"].startswith("wind")]
    assert winds == [(10.0, "wind on box +0.30, +0.00 N"), (12.0, "wind on box +0.00, +0.00 N")]
    assert "recovers <5 mm" in proc.stdout or "no recovery <5 mm" in proc.stdout


def test_the_emulators_gust_blows_and_stops_over_mavlink(tmp_path):
    gust = '\n[[emulator.world_events]]\nkind = "wind"\nt_s = 14.0\nforce_W_N = [0.3, 0.0]\nduration_s = 1.5\n'
    cfg, _ = emulator_config(tmp_path, extra=gust, duration_s=5.0)
    out = tmp_path / "run"
    proc = catenary("launch", "--config", str(cfg), "--lockstep", "--out", str(out))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    events = json.loads((out / "summary.json").read_text())["emulator"]["events"]
    winds = [(e["t_s"], e["text"]) for e in events if e["text"].startswith("wind")]
    assert [text for _, text in winds] == ["wind on box +0.30, +0.00 N", "wind on box +0.00, +0.00 N"], winds
    assert winds[0][0] == pytest.approx(14.0, abs=0.01) and winds[1][0] == pytest.approx(15.5, abs=0.01)
