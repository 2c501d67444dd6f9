"""Property tests: for any rotor commands (NaN and out of range included) and any attitude, a body's
angular acceleration is PX4's effectiveness applied to its rotor thrusts, its thrust axis is the
attitude's, and its attitude stays a unit quaternion."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_backend.quadrotor import QuadrotorBody, clip_command
from tests.unit.test_quadrotor import body_params, px4_moment_FRD

command = st.one_of(st.floats(-0.5, 1.5), st.just(math.nan))
commands = st.lists(command, min_size=4, max_size=4)
unit_q = (
    st.tuples(*[st.floats(-1.0, 1.0)] * 4)
    .filter(lambda q: 0.1 < math.sqrt(sum(c * c for c in q)))
    .map(lambda q: tuple(c / math.sqrt(sum(x * x for x in q)) for c in q))
)
rates = st.tuples(*[st.floats(-3.0, 3.0)] * 3)


@settings(max_examples=200, deadline=None)
@given(u=commands, q=unit_q)
def test_angular_acceleration_is_px4s_effectiveness_on_the_rotor_thrusts(u, q):
    p = body_params(rot_drag_Nms=0.0)
    thrusts = [clip_command(x) * p.thrust_max_N for x in u]
    body = QuadrotorBody(p, q, rotor_thrust_N=thrusts)
    body.set_commands(u)  # already at their targets: the lag changes nothing
    dt = 1e-5
    body.step(dt)
    J = np.array([1.0, 1.0, 2.0]) * p.inertia_kgm2
    np.testing.assert_allclose(np.array(body.omega_B_radps) / dt, px4_moment_FRD(thrusts) / J, rtol=1e-9, atol=1e-9)
    # b3 is the body's -z axis in W: unit, and its up component is the attitude's cos(tilt).
    w, x, y, z = body.q_NB
    assert math.isclose(math.hypot(*body.b3_W), 1.0, rel_tol=1e-12)
    assert math.isclose(body.b3_W[2], 1.0 - 2.0 * (x * x + y * y), abs_tol=1e-12)


@settings(max_examples=50, deadline=None)
@given(sequence=st.lists(commands, min_size=1, max_size=20), q=unit_q, omega=rates)
def test_attitude_stays_a_unit_quaternion_and_rates_finite(sequence, q, omega):
    body = QuadrotorBody(body_params(), q, omega)
    for u in sequence:
        body.set_commands(u)
        for _ in range(50):
            body.step(1e-3)
    assert math.isclose(math.sqrt(sum(c * c for c in body.q_NB)), 1.0, rel_tol=1e-12)
    assert all(math.isfinite(w) for w in body.omega_B_radps)
    assert all(0.0 <= t <= body.params.thrust_max_N * (1 + 1e-12) for t in body.rotor_thrust_N)
