"""Wind as an in-process event: a gust pushes the box off its path in the box-level and the full
plant, ends when its duration is over, and the run's metrics report the peak and the recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.config import WindConfig, load_config
from gcs.core.metrics import disturbance_metrics
from sim_backend.box_plant import BoxTruth, rk4_step
from sim_backend.experiments import (
    disturbance_s,
    events_of,
    ground_plant_state,
    mission_world_events,
    plant_params_of,
    run_experiment,
    run_full_experiment,
)
from sim_backend.flight_stacks import FlightStacks
from sim_backend.plant import Plant
from tests.conftest import ROOT

GUST = WindConfig(kind="wind", t_s=3.0, force_W_N=(0.3, 0.0), duration_s=1.0)


def short(path: str, duration_s: float, events=(GUST,), runs: int = 1):
    cfg = load_config(ROOT / path)
    sim = cfg.sim.model_copy(update={"duration_s": duration_s, "metrics_window_s": [0.0, duration_s]})
    return cfg.model_copy(update={"sim": sim, "events": list(events), "runs": cfg.runs[:runs]})


def test_a_steady_wind_accelerates_the_box_as_a_force_on_its_centre_of_mass():
    box = BoxTruth(0.2, 0.1, (0.5, 0.9), (-0.5, 0.9), 0.0, wind_W_N=(0.3, -0.1))
    x = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(1000):
        x = rk4_step(x, (0.0,) * 4, box, 1e-3)
    assert x[0] == pytest.approx(0.5 * 1.5, rel=1e-9) and x[1] == pytest.approx(-0.5 * 0.5, rel=1e-9)
    assert x[2] == 0.0  # no torque


def test_a_gust_ends_and_the_box_plant_applies_it_in_time_order():
    cfg = short("configs/paper_exp3.toml", 6.0)
    assert [(type(e).__name__, e.t_s, e.force_W_N) for e in events_of(cfg)] == [
        ("Wind", 3.0, (0.3, 0.0)),
        ("Wind", 4.0, (0.0, 0.0)),
    ]
    assert disturbance_s(cfg) == (3.0, 4.0)


def test_the_box_level_plant_is_pushed_off_its_path_by_the_gust_and_comes_back():
    calm, gusty = (run_experiment(short("configs/paper_exp3.toml", 6.0, events))[0] for events in ((), (GUST,)))
    (c_log, _), (g_log, m) = calm, gusty
    t = g_log.columns["t_s"]
    before, during = t < 3.0, (t >= 3.0) & (t < 4.0)
    err_calm, err_gust = c_log.columns["pos_err_m"], g_log.columns["pos_err_m"]
    assert np.array_equal(err_calm[before], err_gust[before])  # nothing before the gust
    assert err_gust[during].max() > err_calm[during].max() + 0.005  # pushed off by several mm
    assert [text for _, text in g_log.events[:2]] == ["wind on box +0.30, +0.00 N", "wind on box +0.00, +0.00 N"]
    assert m["disturbance_s"] == [3.0, 4.0] and m["peak_pos_err_after_disturbance_m"] == pytest.approx(
        err_gust[t >= 3.0].max()
    )


def test_the_full_plant_is_pushed_off_its_path_by_the_gust():
    cfg = short("configs/full_gust.toml", 5.0)
    log, m = run_full_experiment(cfg)[0]
    t, err = log.columns["t_s"], log.columns["pos_err_m"]
    assert err[(t >= 3.0) & (t < 4.5)].max() > 2.0 * err[(t >= 1.5) & (t < 3.0)].max()
    texts = [(round(t_s, 3), text) for t_s, text in log.events if text.startswith("wind")]
    assert texts == [(3.0, "wind on box +0.30, +0.00 N"), (4.0, "wind on box +0.00, +0.00 N")]
    assert m["slip_events"] == 0 and m["peak_pos_err_after_disturbance_m"] == pytest.approx(err[t >= 3.0].max())


def test_the_emulators_wind_with_a_duration_ends_in_process_too():
    cfg = load_config(ROOT / "configs/emulator.toml")
    world = [
        {"kind": "wind", "t_s": 12.0, "force_W_N": (0.1, 0.0)},
        {"kind": "wind", "t_s": 20.0, "force_W_N": (0.3, 0.0), "duration_s": 2.0},
    ]
    cfg = cfg.model_validate({**cfg.model_dump(), "emulator": {**cfg.emulator.model_dump(), "world_events": world}})
    params = plant_params_of(cfg)
    stacks = FlightStacks(Plant(params, ground_plant_state(params), 1e-3))
    seen = []
    for e in mission_world_events(cfg):
        e.apply(stacks)
        seen.append((e.t_s, stacks.plant.external_force_W_N))
    assert seen == [(12.0, (0.1, 0.0)), (20.0, (0.3, 0.0)), (22.0, (0.1, 0.0))]  # back to the wind before the gust


def columns(t, pos, theta):
    return {"t_s": np.asarray(t, float), "pos_err_m": np.asarray(pos, float), "theta_err_deg": np.asarray(theta, float)}


def test_recovery_is_timed_from_the_end_of_the_disturbance_and_peaks_from_its_start():
    t = np.arange(0.0, 10.0, 0.01)
    pos = np.where((t >= 2.0) & (t < 5.0), 0.04, 0.001)  # 4 cm from 2 s until 5 s
    theta = np.where((t >= 2.0) & (t < 7.5), -2.0, 0.1)  # the angle rings longer, negative
    m = disturbance_metrics(columns(t, pos, theta), (2.0, 4.0))
    assert m["disturbance_s"] == [2.0, 4.0]
    assert m["recovery_time_5mm_s"] == pytest.approx(1.0) and m["recovery_time_2cm_s"] == pytest.approx(1.0)
    assert m["recovery_time_theta_0p5deg_s"] == pytest.approx(3.5)
    assert m["peak_pos_err_after_disturbance_m"] == 0.04 and m["peak_theta_err_after_disturbance_deg"] == 2.0
    never = disturbance_metrics(columns(t, np.full_like(t, 0.01), theta), (2.0, 4.0))
    assert never["recovery_time_5mm_s"] is None and math.isfinite(never["recovery_time_2cm_s"])
