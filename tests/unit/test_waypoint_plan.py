"""A waypoint path as the mission's track: the transfer brings the box onto its first point at rest,
the plan checks refuse a path that leaves the fence or dips below the rest height between its points
or needs more thrust than allowed (one line each), and an accepted path is flown to completion."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.build import mission_core, verdict_settings
from gcs.config import load_config
from gcs.core.mission import MissionPlan, Phase
from gcs.core.verdict import judge
from sim_backend.experiments import run_full_mission
from tests.conftest import ROOT

GROUND = (0.0, 0.8, 0.0)  # the box at rest on the emulator's ground (contacts 0.8 m below its centre)
DIAMOND = [(0.0, 2.0, 0.0), (1.0, 3.0, 0.0), (0.0, 4.2, 5.0), (-1.0, 3.0, 0.0), (0.0, 2.0, 0.0)]
# Every point at least 0.2 m above the rest height (0.8 m), but the path from the second to the third
# carries the speed it came down with below the rest height (to z = 0.12 m).
DIP = [(0.0, 3.0, 0.0), (0.3, 1.0, 0.0), (2.0, 1.0, 0.0), (2.3, 3.0, 0.0)]


def config(points=DIAMOND, speed_mps=1.0, **limits):
    cfg = load_config(ROOT / "configs/full_waypoints.toml")
    return cfg.model_copy(
        update={
            "trajectory": cfg.trajectory.model_copy(update={"points": points, "speed_mps": speed_mps}),
            "limits": cfg.limits.model_copy(update=limits),
        }
    )


def smooth_through_the_transfer(plan: MissionPlan) -> np.ndarray:
    """The reference's floats every control tick (10 ms) from before the transfer into the track,
    checked free of steps: a step of d in a float, or of an acceleration's slope (a jerk step of
    d / 0.01 s), is a second difference of d; the smooth paths here stay under 4e-4."""
    ts = np.arange(plan.starts[Phase.TRANSFER] - 1.0, plan.starts[Phase.TRACK] + 5.0, 0.01)
    rows = np.array([plan.reference.floats(t) for t in ts])
    assert np.abs(np.diff(rows, 2, axis=0)).max() < 2e-3
    return rows


def test_the_transfer_brings_the_box_onto_the_first_point_at_rest_and_the_path_follows():
    core = mission_core(config(), GROUND)
    plan = MissionPlan(GROUND, core.track, 0.0, core.settings.timing)  # as the mission and its checks plan
    start = plan.starts[Phase.TRACK]
    f = np.array(plan.reference.floats(start))
    assert np.allclose(f[[0, 1, 6]], DIAMOND[0][:2] + (0.0,)) and np.allclose(f[[2, 3, 4, 5, 7, 8]], 0.0)
    rows = smooth_through_the_transfer(plan)
    assert rows[:, 1].min() >= GROUND[1] - 1e-9  # never below the rest height on the way


def test_a_looped_path_is_joined_moving_as_a_circle_is():
    cfg = config(DIAMOND[:4])
    cfg = cfg.model_copy(update={"trajectory": cfg.trajectory.model_copy(update={"loop": True})})
    core = mission_core(cfg, GROUND)
    plan = MissionPlan(GROUND, core.track, 0.0, core.settings.timing)
    start = plan.starts[Phase.TRACK]
    f = np.array(plan.reference.floats(start))
    assert np.allclose(f, core.track.floats(0.0)) and np.hypot(f[2], f[3]) > 0.3  # on the loop, moving
    smooth_through_the_transfer(plan)
    assert core.preflight_problems() == []


def test_the_shipped_path_passes_the_plan_checks():
    assert mission_core(config(), GROUND).preflight_problems() == []


@pytest.mark.parametrize(
    "cfg, expected",
    [
        (config(DIP), "the planned box path dips to z"),
        (config(geofence_y_m=(-1.3, 1.3)), "the planned vehicle 1 path leaves the geofence"),
        (config(speed_mps=3.0), "thrust margin: vehicle"),
    ],
    ids=["below-rest-between-points", "overshoot-out-of-the-fence", "thrust"],
)
def test_the_plan_checks_refuse_a_path_with_one_line(cfg, expected):
    points = cfg.trajectory.points
    assert min(z for _, z, _ in points) >= GROUND[1] + 0.2  # the points themselves are all above the rest height
    y_lo, y_hi = cfg.limits.geofence_y_m
    assert all(y_lo + 0.3 <= y <= y_hi - 0.3 for y, _, _ in points)  # and well inside the fence
    problems = mission_core(cfg, GROUND).preflight_problems()
    assert len(problems) == 1 and problems[0].startswith(expected) and "\n" not in problems[0], problems


@pytest.mark.slow
def test_the_shipped_path_is_flown_to_completion_within_the_tolerance():
    cfg = config()
    sim, problems, core = run_full_mission(cfg)
    assert problems == [] and sim is not None
    verdict = judge(core.facts, core.phases, core.failsafes, verdict_settings(cfg), (), sim.truth)
    assert verdict.completed and core.failsafes == [], verdict.causes
    assert core.facts.track_rms_m < min(cfg.mission.track_tolerance_m, 0.005)
    assert sim.truth.slips == 0 and all(sim.truth.vehicles_landed)
