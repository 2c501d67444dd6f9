"""References: analytic derivatives agree with finite differences; minimum jerk meets its ends; the
blends meet theirs and stay between their two trajectories."""

import math

import numpy as np
import pytest

from gcs.core.trajectory import (
    REFERENCE_FLOATS,
    Blend,
    Circle,
    FigureEight,
    Handover,
    MinimumJerk,
    SetPoint,
    VerticalLine,
    Waypoints,
)
from tests.conftest import circle

TRAJECTORIES = [
    circle(),  # the paper's, from gcs.config
    Circle(0.2, 1.5, 0.7, 0.8, 0.3, 0.1, 0.2, 1.3),
    FigureEight(0.0, 2.0, 1.0, 0.6, 0.7, 0.1),
    MinimumJerk((0.0, 0.0, 0.0), (1.5, 2.0, 0.4), 1.0, 3.0),
    SetPoint(0.3, 1.2, 0.1),
    # Both move during the blend (t in [1, 3]): the product-rule terms are checked too.
    Blend(Circle(0.2, 1.5, 0.7, 0.8, 0.3, 0.1, 0.2, 1.3), FigureEight(0.0, 2.0, 1.0, 0.6, 0.7, 0.1), 1.0, 2.0),
    Handover(Circle(0.2, 1.5, 0.7, 0.8, 0.3, 0.1, 0.2, 1.3), VerticalLine(0.5, 1.0, -0.7, 3.0, 0.2), 1.0, 2.0),
    # Segments of unequal length (t = 1.9 and 2.5 in one, 3.3 in the next); looped, t = 0.37 is just after the wrap.
    Waypoints(((0.0, 1.5, 0.0), (1.2, 2.5, 0.1), (0.2, 3.1, -0.1), (-1.0, 2.0, 0.05)), (0.2, 1.5, 3.0, 4.5)),
    Waypoints(((0.0, 1.5, 0.0), (1.2, 2.5, 0.1), (-1.0, 2.0, 0.05)), (0.3, 1.5, 3.0, 4.0), loop=True),
]


def pose(traj, t):
    r = traj.at(t)
    return np.array([r.p_W_m[0], r.p_W_m[1], r.theta_rad])


def vel(traj, t):
    r = traj.at(t)
    return np.array([r.v_W_mps[0], r.v_W_mps[1], r.omega_radps])


def acc(traj, t):
    r = traj.at(t)
    return np.array([r.a_W_mps2[0], r.a_W_mps2[1], r.alpha_radps2])


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=lambda t: type(t).__name__)
@pytest.mark.parametrize("t", [0.37, 1.9, 2.5, 3.3])
def test_derivatives_match_finite_differences(traj, t):
    h = 1e-5
    assert np.allclose((pose(traj, t + h) - pose(traj, t - h)) / (2 * h), vel(traj, t), atol=1e-6)
    assert np.allclose((vel(traj, t + h) - vel(traj, t - h)) / (2 * h), acc(traj, t), atol=1e-5)


def test_paper_circle():
    r = circle().at(math.pi / 2)  # gcs.config's default circle
    assert np.allclose(r.p_W_m, [0.0, 1.0])
    assert np.allclose(r.a_W_mps2, [0.0, -1.0])


def test_minimum_jerk_starts_and_ends_at_rest():
    mj = MinimumJerk((0.0, 0.0, 0.0), (1.0, 2.0, 0.5), 2.0, 4.0)
    for t in (0.0, 2.0, 6.0, 9.0):
        assert np.allclose(vel(mj, t), 0.0) and np.allclose(acc(mj, t), 0.0)
    assert np.allclose(pose(mj, 1.0), [0, 0, 0])
    assert np.allclose(pose(mj, 7.0), [1.0, 2.0, 0.5])
    assert np.allclose(pose(mj, 4.0), [0.5, 1.0, 0.25])  # symmetric about the midpoint


def test_reference_values_are_read_only():
    r = circle().at(0.0)
    with pytest.raises(ValueError):
        r.p_W_m[0] = 5.0


# Pairs that move during the blend, far apart (a hover point and a circle, as in the transfer) or
# crossing each other (two circles of different speeds and phases).
PAIRS = [
    (SetPoint(0.0, 1.2, 0.0), Circle(0.0, 2.5, 1.0, 1.5, 0.0, 0.0, 0.0, 0.0)),
    (Circle(0.0, 2.5, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0), SetPoint(0.3, 1.2, 0.2)),
    (Circle(0.2, 1.5, 0.7, 0.8, 0.3, 0.1, 0.2, 1.3), Circle(-0.1, 1.8, 1.1, -1.7, 2.0, -0.2, 0.3, 0.9)),
    (FigureEight(0.0, 2.0, 1.0, 0.6, 0.7, 0.1), VerticalLine(0.4, 3.0, -0.7, 2.0, -0.1)),
]


@pytest.mark.parametrize("kind", [Blend, Handover])
@pytest.mark.parametrize("a, b", PAIRS)
def test_blends_meet_both_trajectories_in_all_nine_floats(kind, a, b):
    t0, T = 1.3, 2.5
    bl = kind(a, b, t0, T)
    assert len(bl.floats(t0)) == len(REFERENCE_FLOATS)
    # At the ends (each end's own branch) and just inside them (the blend's formula).
    assert bl.floats(t0) == a.floats(t0) and bl.floats(t0 + T) == b.floats(t0 + T)
    np.testing.assert_allclose(bl.floats(t0 + 1e-9), a.floats(t0 + 1e-9), atol=1e-7)
    np.testing.assert_allclose(bl.floats(t0 + T - 1e-9), b.floats(t0 + T - 1e-9), atol=1e-7)
    for t in (0.0, t0 - 1e-3, t0 + T + 1e-3, 9.0):  # outside the window, the one or the other
        assert bl.floats(t) == (a if t < t0 else b).floats(t)


@pytest.mark.parametrize("a, b", PAIRS)
def test_blend_stays_between_its_two_trajectories(a, b):
    """The convex blend: every coordinate between the two trajectories' at the same instant (the
    quintic it replaced undershot: a transfer onto a 1.5 rad/s circle dipped 0.55 m below the hover
    point)."""
    t0, T = 0.7, 5.0
    bl = Blend(a, b, t0, T)
    for t in np.linspace(t0, t0 + T, 1001):
        r, ra, rb = bl.floats(t), a.floats(t), b.floats(t)
        for i in (0, 1, 6):  # y, z, theta
            assert min(ra[i], rb[i]) - 1e-12 <= r[i] <= max(ra[i], rb[i]) + 1e-12


def test_blend_is_the_degree_7_smoothstep_between_two_setpoints():
    bl = Blend(SetPoint(0.0, 1.0, 0.0), SetPoint(2.0, 3.0, 0.4), 1.0, 2.0)
    for tau in (0.25, 0.5, 0.8):
        s = 35 * tau**4 - 84 * tau**5 + 70 * tau**6 - 20 * tau**7
        ds = 140 * tau**3 * (1 - tau) ** 3 / 2.0  # per second: T = 2
        r = bl.floats(1.0 + 2.0 * tau)
        np.testing.assert_allclose([r[0], r[1], r[6]], [2 * s, 1 + 2 * s, 0.4 * s], atol=1e-12)
        np.testing.assert_allclose([r[2], r[3], r[7]], [2 * ds, 2 * ds, 0.4 * ds], atol=1e-12)
    assert bl.floats(2.0)[1] == pytest.approx(2.0)  # symmetric about the midpoint


@pytest.mark.parametrize("kind", [Blend, Handover])
def test_blends_need_a_positive_duration(kind):
    with pytest.raises(ValueError):
        kind(SetPoint(0.0, 1.0, 0.0), SetPoint(1.0, 1.0, 0.0), 0.0, 0.0)
