"""`catenary simulate --plant full`: the whole chain in-process at 100 Hz with 10 ms delay each way."""

import json
import re
import subprocess
import sys

import pytest

from gcs.report.runlog import read_csv
from sim_backend.full_log import FULL_LOG_COLUMNS
from tests.conftest import ROOT

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = {}
    for n in (1, 2, 3, 4):
        d = tmp_path_factory.mktemp(f"full{n}")
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "simulate", "--experiment", str(n), "--plant", "full", "--out", str(d)],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=ROOT,
        )
        assert proc.returncode == 0, proc.stderr
        summary = json.loads((d / "summary.json").read_text())
        assert summary["plant"] == "full" and summary["experiment"] == n
        out[n] = (d, {r["name"]: r["metrics"] for r in summary["runs"]})
    return out


def test_exp2_known_contacts_tracks_without_slip_or_slack(full):
    m = full[2][1]["qp"]
    assert m["rms_pos_m"] < 0.01 and m["rms_theta_deg"] < 1.0
    assert m["slip_events"] == 0 and m["slack_fraction_after_1s"] == 0.0


def test_exp3_unknown_box_and_contacts(full):
    m = full[3][1]["adaptive"]
    assert m["rms_pos_m"] < 0.02 and m["slip_events"] == 0


def test_exp4_adaptive_recovers_from_the_mass_step(full):
    m = full[4][1]["adaptive"]
    assert m["recovery_time_2cm_s"] is not None and m["recovery_time_2cm_s"] <= 3.0
    assert m["slip_events"] == 0
    assert abs(m["mass_estimate_final_kg"] - 0.2) < 0.02


def test_exp1_pseudo_inverse_slips_off_the_edges(full):
    m = full[1][1]["pinv_feedforward"]
    assert m["slip_events"] > 0 and m["released"]


def test_full_outputs(full):
    d, _ = full[4]
    log = read_csv(d / "adaptive.csv")
    assert list(log) == list(FULL_LOG_COLUMNS)
    assert len(log["t_s"]) == 2001  # 100 Hz over 20 s
    for name in ("snapshots_adaptive.png", "path_adaptive.png", "tracking.png", "tensions_adaptive.png"):
        assert (d / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (d / "adaptive.gif").read_bytes()[:6] == b"GIF89a"


def test_full_log_columns_are_documented():
    doc = (ROOT / "docs/run-log.md").read_text()
    for column in FULL_LOG_COLUMNS:
        documented = re.sub(r"^v[1-4]_", "v<n>_", column)
        assert f"`{documented}`" in doc, column
