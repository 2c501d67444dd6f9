"""References: analytic derivatives agree with finite differences; minimum jerk meets its ends."""

import math

import numpy as np
import pytest

from gcs.core.trajectory import Circle, FigureEight, MinimumJerk, SetPoint

TRAJECTORIES = [
    Circle(),
    Circle(0.2, 1.5, 0.7, 0.8, 0.3, 0.1, 0.2, 1.3),
    FigureEight(0.0, 2.0, 1.0, 0.6, 0.7, 0.1),
    MinimumJerk((0.0, 0.0, 0.0), (1.5, 2.0, 0.4), 1.0, 3.0),
    SetPoint(0.3, 1.2, 0.1),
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
    r = Circle().at(math.pi / 2)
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
    r = Circle().at(0.0)
    with pytest.raises(ValueError):
        r.p_W_m[0] = 5.0
