"""The verdict: `completed` only when the box was carried, else the first cause named."""

import math

from gcs.core.mission_io import VehicleInput
from gcs.core.types import BoxState
from gcs.core.verdict import MissionFacts, Truth, VerdictSettings, judge
from tests.conftest import MISSION_PHASES

SETTINGS = VerdictSettings(
    lift_clearance_m=0.2, track_tolerance_m=0.05, set_down_tolerance_m=0.05, level_tolerance_rad=math.radians(5.0)
)
PHASES = [(name, float(t)) for t, name in enumerate(MISSION_PHASES)]
LANDED = tuple(VehicleInput(j + 1, None, 0.0, 0.0, "LAND", False, True) for j in range(4))


def facts(**changes) -> MissionFacts:
    f = MissionFacts(
        ground_z_m=0.8,
        lift_clearance_m=0.4,
        highest_m=0.4,
        track_ticks=100,
        track_sq_err_m2=100 * 0.003**2,
        track_max_err_m=0.004,
        final_box=BoxState(60.0, (0.0, 0.8), 0.0, (0.0, 0.0), 0.0),
        final_vehicles=LANDED,
    )
    for k, v in changes.items():
        setattr(f, k, v)
    return f


def truth(**changes) -> Truth:
    base = dict(
        box_z_m=0.8,
        box_theta_rad=0.0,
        slips=0,
        cables_attached=(True, True),
        vehicles_landed=(True,) * 4,
        vehicles_armed=(False,) * 4,
    )
    return Truth(**{**base, **changes})


def test_a_carried_box_is_completed():
    v = judge(facts(), PHASES, [], SETTINGS, truth=truth())
    assert v.completed and v.cause is None and v.causes == ()


def test_a_box_that_never_lifted_is_the_first_cause_even_without_a_failsafe():
    v = judge(facts(lift_clearance_m=0.01), PHASES, [], SETTINGS, truth=truth())
    assert not v.completed and v.cause.startswith("box never lifted (+0.01 m above its rest height")


def test_tracking_over_the_tolerance_is_named_with_its_figure():
    v = judge(facts(track_sq_err_m2=100 * 1.9**2), PHASES, [], SETTINGS, truth=truth())
    assert v.cause == "tracking error 1.9 m over 0.05 m (RMS over the track)"


def test_any_failsafe_means_not_completed():
    v = judge(facts(), PHASES, ["operator abort (Ctrl-C): team descent"], SETTINGS, truth=truth())
    assert v.cause == "failsafe: operator abort (Ctrl-C): team descent"


def test_the_plant_truth_decides_slips_set_down_and_landing():
    assert judge(facts(), PHASES, [], SETTINGS, truth=truth(slips=2)).cause == "2 cable slips (plant truth)"
    v = judge(facts(), PHASES, [], SETTINGS, truth=truth(box_z_m=0.3, box_theta_rad=1.57))
    assert v.cause == "box not set down: -0.50 m from its rest height at the end (plant truth)"
    v = judge(facts(), PHASES, [], SETTINGS, truth=truth(vehicles_armed=(False, False, True, False)))
    assert v.cause == "vehicle 3 still armed at the end (plant truth)"


def test_without_truth_the_measurements_decide():
    armed = LANDED[:1] + (VehicleInput(2, None, 0.0, 0.0, "OFFBOARD", True, False),) + LANDED[2:]
    assert judge(facts(final_vehicles=armed), PHASES, [], SETTINGS).cause == "vehicle 2 still armed at the end"
    tilted = BoxState(60.0, (0.0, 0.8), 0.3, (0.0, 0.0), 0.0)
    assert judge(facts(final_box=tilted), PHASES, [], SETTINGS).cause.startswith("box not set down level: 17.2 deg")


def test_a_refused_preflight_and_a_dry_run_are_never_completed():
    v = judge(facts(), [], [], SETTINGS, preflight_problems=["thrust margin: vehicle 1 needs 1.05"])
    assert v.cause == "preflight: thrust margin: vehicle 1 needs 1.05"
    assert judge(facts(), PHASES, [], SETTINGS, dry_run=True).cause.startswith("dry run: ")


def test_a_mission_cut_short_is_not_completed():
    v = judge(facts(), PHASES[:-1], [], SETTINGS, truth=truth())
    assert v.cause == "the mission did not finish"


def test_level_means_at_the_angle_the_box_rested_at_before_take_off():
    """A box whose bottom edges differ in height in {B} rests tilted: set down so again, it is level."""
    tilted = BoxState(60.0, (0.0, 0.8), 0.1, (0.0, 0.0), 0.0)
    assert judge(facts(final_box=tilted, ground_theta_rad=0.1), PHASES, [], SETTINGS).completed
    off = judge(facts(final_box=tilted, ground_theta_rad=-0.1), PHASES, [], SETTINGS).cause
    assert off.startswith("box not set down level: 11.5 deg from its rest angle")
