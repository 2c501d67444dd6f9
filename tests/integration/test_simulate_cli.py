"""`catenary simulate` end to end, as a user runs it: the paper's Experiments 1-4 at box level."""

import json
import subprocess
import sys

import pytest

from gcs.report.runlog import read_csv
from sim_backend.box_sim import LOG_COLUMNS
from tests.conftest import ROOT

pytestmark = pytest.mark.slow


def simulate(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "simulate", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd or ROOT,
    )


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = {}
    for n in (1, 2, 3, 4):
        d = tmp_path_factory.mktemp(f"exp{n}")
        proc = simulate("--experiment", str(n), "--out", str(d))
        assert proc.returncode == 0, proc.stderr
        summary = json.loads((d / "summary.json").read_text())
        out[n] = (d, summary, {r["name"]: r["metrics"] for r in summary["runs"]}, proc)
    return out


REQUIRED = {
    "rms_pos_m",
    "rms_theta_deg",
    "max_pos_err_m",
    "window_s",
    "max_cone_violation_deg",
    "min_tension_N",
    "max_tension_N",
    "slip_events",
}


def test_summary_schema(results):
    names = {
        1: {"pinv_feedforward", "pinv_as_written"},
        2: {"qp"},
        3: {"adaptive", "nonadaptive"},
        4: {"adaptive", "nonadaptive"},
    }
    for n, (_, summary, metrics, _) in results.items():
        assert summary["experiment"] == n and summary["plant"] == "box"
        assert set(metrics) == names[n]
        for m in metrics.values():
            assert REQUIRED <= set(m) and m["window_s"] == [10.0, 20.0]
    for m in results[4][2].values():
        assert "recovery_time_5mm_s" in m
    assert "mass_estimate_final_kg" in results[4][2]["adaptive"]


def test_exp1_pseudo_inverse(results):
    m = results[1][2]
    assert m["pinv_feedforward"]["rms_pos_m"] < 1e-3
    assert abs(m["pinv_as_written"]["rms_pos_m"] - 0.0228) <= 0.05 * 0.0228
    assert m["pinv_feedforward"]["max_cone_violation_deg"] > 20
    assert m["pinv_feedforward"]["slip_events"] > 0


def test_exp2_cone_qp(results):
    m = results[2][2]["qp"]
    assert m["rms_pos_m"] < 1e-3 and m["rms_theta_deg"] < 0.1
    assert m["max_cone_violation_deg"] < 0.01
    assert m["min_tension_N"] >= 0 and m["slip_events"] == 0


def test_exp3_adaptive_unknown_parameters(results):
    m = results[3][2]
    assert m["adaptive"]["rms_pos_m"] < 1e-3
    assert m["adaptive"]["mass_estimate_within_2pct_from_s"] <= 10.0
    assert abs(m["adaptive"]["mass_estimate_final_kg"] - 0.1) <= 0.002
    assert m["nonadaptive"]["rms_pos_m"] >= 100 * m["adaptive"]["rms_pos_m"]


def test_exp4_mass_step(results):
    m = results[4][2]
    assert m["nonadaptive"]["rms_pos_m"] > 0.2
    assert m["adaptive"]["recovery_time_5mm_s"] is not None and m["adaptive"]["recovery_time_5mm_s"] < 2.0
    assert m["nonadaptive"]["recovery_time_5mm_s"] is None


def test_outputs_log_figures_and_table(results):
    d, summary, _, proc = results[4]
    for name in ("tracking.png", "estimates.png", "tensions_adaptive.png", "tensions_nonadaptive.png"):
        assert (d / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    log = read_csv(d / "adaptive.csv")
    assert list(log) == list(LOG_COLUMNS)
    assert len(log["t_s"]) == 20001  # every control tick at 1 kHz over 20 s
    assert "adaptive" in proc.stdout and "rms pos" in proc.stdout
    assert "100%" in proc.stderr  # progress display


def test_log_columns_are_documented():
    doc = (ROOT / "docs/run-log.md").read_text()
    for column in LOG_COLUMNS:
        assert f"`{column}`" in doc


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--experiment", "7"], "unknown experiment 7"),
        (["--config", "does/not/exist.toml"], "no such config file"),
        (["--experiment", "1", "--config", "configs/paper_exp2.toml"], "describes experiment 2"),
    ],
)
def test_bad_input_is_one_clear_line(args, needle):
    proc = simulate(*args)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_bad_config_values_are_one_clear_line(tmp_path):
    text = (ROOT / "configs/paper_exp2.toml").read_text()
    for old, new, needle in (
        ("mass_kg = 0.1\ninertia", "mass_kg = -1.0\ninertia", "box.mass_kg"),
        ("cable2_deg = [25.0, 75.0]", "cable2_deg = [0.0, 200.0]", "cones.cable2_deg"),
        ("k_omega_Nmsprad", "k_omega", "pd.k_omega"),
    ):
        p = tmp_path / "bad.toml"
        p.write_text(text.replace(old, new, 1))
        proc = simulate("--config", str(p), "--out", str(tmp_path / "o"))
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode != 0 and len(lines) == 1 and needle in lines[0], proc.stderr
