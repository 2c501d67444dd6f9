"""The figures a reader puts in a paper: what the plotting code decides (phase bands from the run's
records, where a log error axis ends, where the box outline is drawn) and that each figure is written.

The figures come from real runs: a short mission in-process on the full plant (phases shortened as
in test_mission_sim) and the paper's Exp. 3 on the box plant, shortened to 2 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.build import estimate_bounds_columns
from gcs.config import load_config
from gcs.report import plots
from gcs.report.error_scale import (
    ANGLE_RESOLUTION_DEG,
    POSITION_RESOLUTION_M,
    is_round_off,
    log_limits,
    round_off_note,
)
from gcs.report.mission_folder import MissionLog, mission_columns, write_mission_folder
from gcs.report.path_plot import box_corners_B, outline_rows, path_figure
from gcs.report.phase_bands import phase_spans, spans_of
from sim_backend.experiments import run_experiment
from tests.conftest import ROOT
from tests.unit.test_mission_sim import config, fly

PNG = b"\x89PNG\r\n\x1a\n"


def assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000, path  # a drawn figure, not an empty canvas


# --- what the code decides -----------------------------------------------------------------------


def test_phase_spans_tile_the_run_in_order():
    t = np.arange(10) * 0.5
    phase = ["lift"] * 3 + ["transfer"] * 4 + ["track"] * 2 + ["release"]
    assert phase_spans(t, phase) == [
        ("lift", 0.0, 1.5),
        ("transfer", 1.5, 3.5),
        ("track", 3.5, 4.5),
        ("release", 4.5, 4.5),
    ]
    assert phase_spans([], []) == []
    assert spans_of({"t_s": t}) == []  # the paper's experiments have no phases: no bands


def test_the_error_axis_spans_four_decades_below_the_peak_never_below_one_micrometre():
    err = np.array([0.0, 6e-8, 1e-9, 2e-3, 0.04])
    lo, hi = log_limits(err, POSITION_RESOLUTION_M)
    assert lo == pytest.approx(4e-6) and hi >= 0.04
    lo, _ = log_limits(np.array([1e-12, 2e-3]), POSITION_RESOLUTION_M)
    assert lo == POSITION_RESOLUTION_M  # 1e-4 x 2 mm is below a micrometre: the floor is the resolution
    # Exp. 1: a 1 m start, then 0.011 mm for most of the run: the plateau stays above the floor.
    settled = np.concatenate([np.linspace(1.0, 1e-3, 200), np.full(1800, 1.1e-5)])
    lo, _ = log_limits(settled, POSITION_RESOLUTION_M)
    assert POSITION_RESOLUTION_M <= lo < 1.1e-5


def test_a_round_off_angle_is_exactly_zero_not_a_log_panel_of_noise():
    theta_deg = np.degrees(np.array([0.0, 1.7e-16, -2.3e-16]))  # Exp. 1's theta: 1e-14 deg noise
    assert is_round_off(theta_deg, ANGLE_RESOLUTION_DEG)
    assert log_limits(theta_deg, ANGLE_RESOLUTION_DEG) is None
    assert round_off_note(theta_deg, "deg").startswith("exactly 0 (round-off")
    assert not is_round_off(np.array([0.0, 0.03]), ANGLE_RESOLUTION_DEG)


def test_box_outlines_are_spread_along_the_path_not_piled_up_where_the_box_rests():
    rest = np.zeros(500)
    y = np.concatenate([rest, np.linspace(0.0, 2.0, 100), np.full(500, 2.0)])
    idx = outline_rows(y, np.zeros_like(y), n=5)
    assert idx[0] == 0 and y[idx[-1]] == 2.0
    assert np.allclose(np.diff(y[idx]), 0.5, atol=0.03)  # evenly along the 2 m


# --- each figure is written, from real runs ------------------------------------------------------


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    cfg = config()
    sim, core, verdict = fly(cfg)
    out = tmp_path_factory.mktemp("mission")
    write_mission_folder(
        cfg,
        out,
        rows=sim.rows,
        phases=core.phases,
        failsafes=core.failsafes,
        verdict=verdict,
        preflight_passed=True,
        title="short mission",
    )
    return cfg, core, mission_columns(sim.rows), out


def test_the_mission_figures_are_written_with_the_path(mission):
    _, _, _, out = mission
    for name in ("tracking.png", "tensions.png", "estimates.png", "path.png"):
        assert_png(out / name)


def test_the_bands_are_the_mission_phases(mission):
    _, core, c, _ = mission
    spans = spans_of(c)
    flown = [name for name, _ in core.phases if name in {s[0] for s in spans}]
    assert [s[0] for s in spans] == flown  # each phase that has records, once, in the order flown
    assert {"take_up_slack", "lift", "transfer", "track", "return", "set_down", "release"} <= set(flown)
    starts = dict(core.phases)
    for name, t0, t1 in spans:
        assert t0 <= t1 and abs(t0 - starts[name]) < 0.05, name  # a band starts where its phase began
    assert all(a[2] == b[1] for a, b in zip(spans, spans[1:]))  # no gaps between bands


def test_the_path_has_the_box_outline_of_the_configured_box(mission, tmp_path):
    cfg, _, c, _ = mission
    corners = box_corners_B(cfg)
    width = abs(corners[0][0] - corners[3][0])
    height = corners[1][1] - corners[0][1]
    assert (width, height) == pytest.approx((cfg.box.p1_B_m[0] - cfg.box.p2_B_m[0], cfg.plant.box_height_m))
    # At rest on the ground the outline's lowest corner is on the ground line.
    lowest = plots.box_outline_W(c, 0, corners)[:, 1].min()
    assert abs(lowest - cfg.plant.ground_z_m) < 0.02
    path_figure(tmp_path / "path.png", MissionLog("mission", c), corners, None)  # no plant: no ground line
    assert_png(tmp_path / "path.png")


@pytest.fixture(scope="module")
def exp3():
    cfg = load_config(ROOT / "configs/paper_exp3.toml")
    cfg = cfg.model_copy(update={"sim": cfg.sim.model_copy(update={"duration_s": 2.0, "metrics_window_s": (1.0, 2.0)})})
    return cfg, run_experiment(cfg)


def test_the_symmetric_law_shows_its_beta_panels_with_bounds_and_truth(exp3, tmp_path):
    cfg, results = exp3
    bounds = estimate_bounds_columns(cfg)
    assert bounds["beta1_hat_kgm"] == tuple(cfg.adaptive.beta1_bounds_kgm)
    assert bounds["beta2_hat"] == tuple(cfg.adaptive.beta2_bounds)
    logs = [log for log, _ in results]
    assert all(math.isfinite(v) for v in logs[0].columns["beta1_true_kgm"][:1])  # the truth to draw
    plots.estimates_figure(tmp_path / "estimates.png", logs, bounds)
    plots.tracking_figure(tmp_path / "tracking.png", logs, "Exp. 3, 2 s")
    for name in ("estimates.png", "tracking.png"):
        assert_png(tmp_path / name)
