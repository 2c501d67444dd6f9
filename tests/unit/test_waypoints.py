"""The waypoint path: through its points at their times, smooth through them, at rest at its ends
(or periodic when looped), minimizing what it says, timed from a speed limit that it then meets."""

import math

import numpy as np
import pytest

from gcs.core.trajectory import MinimumJerk, Waypoints, waypoint_times

POINTS = ((0.0, 2.0, 0.0), (1.2, 3.0, 0.0), (0.0, 4.2, 0.09), (-1.2, 3.0, 0.0), (0.0, 2.0, 0.0))
TIMES = (1.0, 3.5, 5.0, 8.0, 10.0)  # uneven on purpose
H = 1e-9  # just either side of a point's time


def f(path, t):
    return np.array(path.floats(t))


def test_it_passes_through_every_point_at_its_time():
    path = Waypoints(POINTS, TIMES)
    for p, t in zip(POINTS, TIMES):
        y, z, *_, th, _, _ = path.floats(t)
        assert np.allclose((y, z, th), p, atol=1e-12)


@pytest.mark.parametrize("minimize", ["snap", "jerk"])
@pytest.mark.parametrize("loop", [False, True])
def test_position_velocity_and_acceleration_are_continuous_through_the_points(loop, minimize):
    times = TIMES + ((12.0,) if loop else ())
    path = Waypoints(POINTS, times, loop, minimize)
    knots = times[1:-1] if not loop else times[1:]  # looped: the wrap (back at the first point) too
    for t in knots:
        left, right = f(path, t - H), f(path, t + H)
        # Across 2e-9 s every float moves by its derivative times 2e-9 (accelerations by the jerk's).
        assert np.allclose(left, right, atol=1e-7), (t, left - right)


def test_at_rest_at_both_ends_and_holding_outside():
    path = Waypoints(POINTS, TIMES)
    for t in (0.0, TIMES[0], TIMES[0] + H, TIMES[-1] - H, TIMES[-1], 20.0):
        r = f(path, t)
        assert np.allclose(r[[2, 3, 4, 5, 7, 8]], 0.0, atol=1e-7), (t, r)
    assert np.allclose(f(path, -5.0)[[0, 1, 6]], POINTS[0]) and np.allclose(f(path, 50.0)[[0, 1, 6]], POINTS[-1])


def test_a_looped_path_repeats_with_its_period_and_does_not_stop():
    path = Waypoints(POINTS[:4], TIMES[:4] + (10.0,), loop=True)
    for t in (-3.3, 0.4, 2.0, 7.7):
        assert np.allclose(f(path, t), f(path, t + 9.0), atol=1e-9)
    assert math.hypot(*path.floats(1.0)[2:4]) > 0.1  # moving through its first point


def test_two_points_are_the_minimum_jerk_transfer_or_the_septic_smoothstep():
    a, b = (0.0, 1.0, 0.0), (1.5, 2.5, 0.3)
    mj = MinimumJerk(a, b, 2.0, 3.0)
    jerk, snap = Waypoints((a, b), (2.0, 5.0), minimize="jerk"), Waypoints((a, b), (2.0, 5.0))
    for t in np.linspace(0.0, 6.0, 37):
        assert np.allclose(jerk.floats(t), mj.floats(t), atol=1e-9)
        tau = min(max((t - 2.0) / 3.0, 0.0), 1.0)
        s = tau**4 * (35 - 84 * tau + 70 * tau**2 - 20 * tau**3)  # zero velocity, acceleration, jerk at both ends
        assert np.allclose(snap.floats(t)[0:2], [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])], atol=1e-9)


def test_minimizing_snap_leaves_and_reaches_rest_without_a_jerk_step():
    """The vehicles' references follow the box acceleration: a jerk step there is a step in their commands."""
    for minimize, jerk_step in (("snap", False), ("jerk", True)):
        path = Waypoints(POINTS, TIMES, minimize=minimize)
        for t in (TIMES[0], TIMES[-1]):
            before, after = path.floats(t - 1e-4), path.floats(t + 1e-4)
            jerk_before = (path.floats(t - 1e-4)[4] - path.floats(t - 2e-4)[4]) / 1e-4
            jerk_after = (path.floats(t + 2e-4)[4] - after[4]) / 1e-4
            assert (abs(jerk_after - jerk_before) > 0.05) == jerk_step, (minimize, t, jerk_before, jerk_after)
            assert abs(before[4] - after[4]) < 1e-3


def test_the_path_has_less_jerk_than_a_stop_at_every_point():
    """Minimum jerk: flying through the points costs less jerk than stopping at each (chained
    rest-to-rest transfers also interpolate them at the same times)."""

    def jerk_cost(floats, t0, t1, n=4000):
        ts = np.linspace(t0, t1, n)
        acc = np.array([[floats(t)[4], floats(t)[5]] for t in ts])
        jerk = np.diff(acc, axis=0) / (ts[1] - ts[0])
        return float(np.sum(jerk**2) * (ts[1] - ts[0]))

    stops = [MinimumJerk(a, b, t0, t1 - t0) for a, b, t0, t1 in zip(POINTS, POINTS[1:], TIMES, TIMES[1:])]

    def stopping(t):
        return next(s for s in stops if t <= s.t0_s + s.duration_s).floats(t) if t <= TIMES[-1] else stops[-1].floats(t)

    cost = jerk_cost(Waypoints(POINTS, TIMES, minimize="jerk").floats, TIMES[0], TIMES[-1])
    assert cost < 0.7 * jerk_cost(stopping, TIMES[0], TIMES[-1])
    assert cost < jerk_cost(Waypoints(POINTS, TIMES).floats, TIMES[0], TIMES[-1])  # less than the snap spline's


@pytest.mark.parametrize("minimize", ["snap", "jerk"])
@pytest.mark.parametrize("loop", [False, True])
def test_times_from_the_speed_limit_bring_the_peak_speed_to_it(loop, minimize):
    times = waypoint_times(POINTS[:4], 0.8, math.radians(30), loop, minimize)
    assert times[0] == 0.0 and all(a < b for a, b in zip(times, times[1:]))
    path = Waypoints(POINTS[:4], times, loop, minimize)
    ts = np.linspace(0.0, times[-1], 20001)
    speed = max(math.hypot(*path.floats(t)[2:4]) for t in ts)
    rate = max(abs(path.floats(t)[7]) for t in ts)
    assert speed == pytest.approx(0.8, rel=1e-4) and rate <= math.radians(30) * (1 + 1e-4)


def test_a_turn_in_place_is_timed_by_the_angular_rate():
    times = waypoint_times(((0.0, 2.0, 0.0), (0.0, 2.0, 0.5)), 1.0, 0.25, minimize="jerk")
    path = Waypoints(((0.0, 2.0, 0.0), (0.0, 2.0, 0.5)), times, minimize="jerk")
    rate = max(abs(path.floats(t)[7]) for t in np.linspace(0.0, times[-1], 5001))
    assert rate == pytest.approx(0.25, rel=1e-4)
    assert times[-1] == pytest.approx(1.875 * 0.5 / 0.25, rel=1e-4)  # a rest-to-rest quintic peaks at 1.875x its mean


@pytest.mark.parametrize(
    "points, times, loop, match",
    [
        (POINTS[:1], (0.0,), False, "2 to 200 points"),
        (POINTS[:3], (0.0, 1.0), False, "one time per point"),
        (POINTS[:3], (0.0, 1.0, 1.0), False, "strictly increasing"),
        (POINTS[:3], (0.0, 1.0, 2.0), True, "one time per point"),
        (((0.0, math.nan, 0.0), (1.0, 1.0, 0.0)), (0.0, 1.0), False, "finite"),
    ],
)
def test_a_path_that_cannot_be_solved_is_refused(points, times, loop, match):
    with pytest.raises(ValueError, match=match):
        Waypoints(points, times, loop)
    with pytest.raises(ValueError, match="snap or jerk"):
        Waypoints(POINTS[:2], (0.0, 1.0), minimize="crackle")
