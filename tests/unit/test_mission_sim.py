"""The whole mission in-process on the full plant and PX4 models: the verdict from the plant's truth.

Short phases keep each run to a few seconds of wall time; the shipped durations are flown by
tests/integration/test_simulate_mission.py.
"""

from __future__ import annotations

import pytest

from gcs.build import verdict_settings
from gcs.config import load_config
from gcs.core.verdict import judge
from sim_backend.experiments import run_full_mission
from tests.conftest import ROOT

SHORT = {
    "stream_s": 0.5,
    "slack_s": 1.5,
    "ramp_s": 1.0,
    "lift_s": 2.0,
    "transfer_s": 3.0,
    "track_s": 4.0,
    "return_s": 3.0,
    "set_down_s": 2.0,
    "release_s": 1.0,
}


def config(box_mass_kg: float | None = None, **mission):
    cfg = load_config(ROOT / "configs/emulator.toml")
    cfg = cfg.model_copy(update={"mission": cfg.mission.model_copy(update={**SHORT, **mission})})
    if box_mass_kg is not None:
        cfg = cfg.model_copy(update={"box": cfg.box.model_copy(update={"mass_kg": box_mass_kg})})
    return cfg


def fly(cfg):
    sim, problems, core = run_full_mission(cfg)
    assert problems == [] and sim is not None
    verdict = judge(core.facts, core.phases, core.failsafes, verdict_settings(cfg), (), sim.truth)
    return sim, core, verdict


def assert_set_down_and_landed(truth):
    assert truth.slips == 0 and all(truth.cables_attached)
    assert abs(truth.box_z_m - 0.8) < 0.05 and abs(truth.box_theta_rad) < 0.01
    assert all(truth.vehicles_landed) and not any(truth.vehicles_armed)


def test_the_shipped_box_is_carried_and_the_mission_completed():
    sim, core, verdict = fly(config())
    assert verdict.completed, verdict.causes
    assert [p for p, _ in core.phases][-4:] == ["set_down", "release", "land", "done"]
    assert core.facts.track_rms_m < 0.01
    assert_set_down_and_landed(sim.truth)


@pytest.mark.parametrize("box_mass_kg", [2.5, 3.0])
def test_a_box_too_heavy_to_lift_is_left_on_the_ground_and_everyone_lands(box_mass_kg):
    sim, core, verdict = fly(config(box_mass_kg))
    assert not verdict.completed and verdict.cause.startswith("box never lifted"), verdict.causes
    assert "track" not in [p for p, _ in core.phases]
    assert_set_down_and_landed(sim.truth)


def test_the_mission_timeout_sets_the_box_down_and_lands():
    sim, core, verdict = fly(config(timeout_s=12.0))
    assert core.failsafes == ["mission timeout (12 s): team descent"]
    assert not verdict.completed and verdict.cause == "failsafe: mission timeout (12 s): team descent"
    assert_set_down_and_landed(sim.truth)


def test_a_config_whose_track_dips_below_the_rest_height_is_refused():
    cfg = config()
    cfg = cfg.model_copy(update={"trajectory": cfg.trajectory.model_copy(update={"center_m": (0.0, 1.0)})})
    sim, problems, core = run_full_mission(cfg)
    assert sim is None and problems and problems[0].startswith("the planned box path dips")
    verdict = judge(core.facts, [], [], verdict_settings(cfg), problems)
    assert not verdict.completed and verdict.cause.startswith("preflight: the planned box path dips")
