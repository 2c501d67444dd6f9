"""The mission's and the team descent's references join through jerk at every segment boundary.

Why jerk: the vehicle layer places the vehicles from the box reference's acceleration and takes
their accelerations by a 2 ms central second difference, so a jerk step of the box reference is a
one-tick acceleration spike (tens of m/s^2: thrust 0 or 0.9 for a tick). The quintic blends matched
only up to acceleration; the jerk jumped by up to 1.3 m/s^3 at the shipped plan's phase switches.
"""

import numpy as np
import pytest

from gcs.core.mission import DescentPlan, LostLanding, MissionPlan
from gcs.core.trajectory import MinimumJerk, Piecewise, SetPoint, VerticalLine
from tests.conftest import circle, mission_timing

GROUND = (0.0, 0.8, 0.0)
H_S = 1e-4  # finite-difference step for jerk: its error is O(H^2) x the fifth derivative, ~1e-5 m/s^3
EPS_S = 1e-10  # "just before" a boundary: the left segment's own formula


def acc(traj, t):
    f = traj.floats(t)
    return np.array([f[4], f[5], f[8]])


def jerk_left(traj, t):
    """One-sided, second order, from points strictly before t."""
    t = t - EPS_S
    return (3 * acc(traj, t) - 4 * acc(traj, t - H_S) + acc(traj, t - 2 * H_S)) / (2 * H_S)


def jerk_right(traj, t):
    return (-3 * acc(traj, t) + 4 * acc(traj, t + H_S) - acc(traj, t + 2 * H_S)) / (2 * H_S)


def assert_joins_through_jerk(ref: Piecewise):
    for start, _ in ref.segments[1:]:
        before, at = np.array(ref.floats(start - EPS_S)), np.array(ref.floats(start))
        # Position, velocity and acceleration (y, z, theta): EPS_S times their rates, and round-off.
        np.testing.assert_allclose(before, at, rtol=0, atol=1e-8, err_msg=f"jump at t = {start}")
        np.testing.assert_allclose(
            jerk_left(ref, start), jerk_right(ref, start), rtol=0, atol=1e-3, err_msg=f"jerk step at t = {start}"
        )


def shipped_plan(omega=1.0, transfer_s=5.0):
    track = circle(center_y_m=0.0, center_z_m=2.5, radius_m=1.0, omega_radps=omega)
    return MissionPlan(GROUND, track, 0.0, mission_timing(transfer_s=transfer_s, track_s=20.0))


@pytest.mark.parametrize("omega, transfer_s", [(1.0, 5.0), (1.5, 5.0), (1.0, 10.0)])
def test_mission_reference_joins_through_jerk(omega, transfer_s):
    plan = shipped_plan(omega, transfer_s)
    assert len(plan.reference.segments) == 7
    assert_joins_through_jerk(plan.reference)


# Failures while lifting, transferring, tracking (going up, down, on the top), returning, setting
# down; and, for the last ones, in formation with a lost vehicle's landing line.
@pytest.mark.parametrize(
    "t_fail, through",
    [
        (9.0, None),
        (11.0, None),
        (22.0, None),
        (24.3, None),
        (26.9, None),
        (35.0, None),
        (39.0, None),
        (40.6, None),
    ],
)
def test_descent_reference_joins_through_jerk(t_fail, through):
    plan = shipped_plan()
    d = DescentPlan(
        plan.reference, t_fail, GROUND, lifted=True, scale0=1.0, speed_mps=0.7, release_s=2.0, through=through
    )
    # The handover from the mission's reference at the failure, then the descent's own boundaries.
    assert_joins_through_jerk(Piecewise(((0.0, plan.reference), (t_fail, d.reference))))
    assert_joins_through_jerk(d.reference)


@pytest.mark.parametrize(
    "t_fail, through",
    [
        (25.0, LostLanding(-0.4, 3.0, 25.5, 0.6)),
        (30.0, LostLanding(0.8, 2.0, 29.5, -0.2)),
        (30.0, LostLanding(0.8, 2.0, 30.0)),
    ],
)
def test_descent_in_formation_brakes_continuously_to_acceleration(t_fail, through):
    """In formation with a lost vehicle the plan flies on until PX4 switches it to Land, then the
    braking is a quintic (gcs.core.trajectory.Brake): continuous to acceleration where it starts and
    ends; the rest of the descent still joins through jerk."""
    plan = shipped_plan()
    d = DescentPlan(
        plan.reference, t_fail, GROUND, lifted=True, scale0=1.0, speed_mps=0.7, release_s=2.0, through=through
    )
    joined = Piecewise(((0.0, plan.reference), (t_fail, d.reference)))
    line_at = next(k for k, (_, traj) in enumerate(d.reference.segments) if isinstance(traj, VerticalLine))
    for t, _ in d.reference.segments[: line_at + 1]:  # the failure, the switch, the end of the braking
        np.testing.assert_allclose(joined.floats(t - EPS_S), joined.floats(t), rtol=0, atol=1e-8)
    assert_joins_through_jerk(Piecewise(d.reference.segments[line_at:]))  # the slow-down and the rest


def test_the_jerk_check_sees_a_jerk_step():
    """The check above is not blind: a minimum-jerk rise from rest (jerk 0.9 m/s^3 at once) fails it."""
    step = Piecewise(((0.0, SetPoint(0.0, 1.0, 0.0)), (1.0, MinimumJerk((0.0, 1.0, 0.0), (0.0, 1.4, 0.0), 1.0, 3.0))))
    with pytest.raises(AssertionError, match="jerk step"):
        assert_joins_through_jerk(step)
