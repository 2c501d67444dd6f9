"""Property tests: on random point sets the waypoint path interpolates its points, is continuous in
position, velocity and acceleration through them, starts and ends at rest, and its velocity and
acceleration are the derivatives of its position and velocity."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.trajectory import Waypoints

coordinate = st.floats(-3.0, 3.0)
angle = st.floats(-0.5, 0.5)
point = st.tuples(coordinate, coordinate, angle)
duration = st.floats(0.3, 5.0)


@st.composite
def paths(draw):
    n = draw(st.integers(2, 7))
    loop = draw(st.booleans())
    points = tuple(draw(point) for _ in range(n))
    steps = [draw(duration) for _ in range(n - 1 + loop)]
    times = tuple(np.concatenate([[draw(st.floats(0.0, 2.0))], steps]).cumsum().tolist())
    return Waypoints(points, times, loop, draw(st.sampled_from(["snap", "jerk"])))


def scale(path) -> float:
    """A size for the tolerances: the largest value of any float along the path."""
    ts = np.linspace(path.times_s[0], path.times_s[-1], 200)
    return max(1.0, max(max(map(abs, path.floats(t))) for t in ts))


@settings(max_examples=60, deadline=None)
@given(paths())
def test_through_every_point_and_continuous_through_them(path):
    tol = 1e-9 * scale(path)
    for p, t in zip(path.points, path.times_s):
        y, z, *_, th, _, _ = path.floats(t)
        assert np.allclose((y, z, th), p, atol=tol)
    inner = path.times_s[1:] if path.loop else path.times_s[1:-1]
    for t in inner:
        left, right = np.array(path.floats(t - 1e-10)), np.array(path.floats(t + 1e-10))
        assert np.allclose(left, right, atol=1e-6 * scale(path)), (t, left - right)


@settings(max_examples=60, deadline=None)
@given(paths())
def test_at_rest_at_both_ends_unless_looped(path):
    if path.loop:
        assert np.allclose(path.floats(path.times_s[0]), path.floats(path.times_s[-1]), atol=1e-8 * scale(path))
        return
    for t in (path.times_s[0], path.times_s[-1]):
        f = np.array(path.floats(t))
        assert np.allclose(f[[2, 3, 4, 5, 7, 8]], 0.0, atol=1e-8 * scale(path))


@settings(max_examples=60, deadline=None)
@given(paths(), st.floats(0.0, 1.0))
def test_velocity_and_acceleration_are_the_derivatives(path, where):
    h = 1e-5  # inside the path: a minimum-jerk path steps in jerk where it leaves and reaches rest
    t = path.times_s[0] + 2 * h + where * (path.duration_s - 4 * h)
    a, b, c = (np.array(path.floats(t + d)) for d in (-h, 0.0, h))
    # Central differences: off by h^2/6 times the next derivative (below 1e5 here) and by round-off.
    for p, v, acc in ((0, 2, 4), (1, 3, 5), (6, 7, 8)):
        assert abs((c[p] - a[p]) / (2 * h) - b[v]) < 1e-6 * scale(path)
        assert abs((c[v] - a[v]) / (2 * h) - b[acc]) < 1e-5 * scale(path)
