"""The mission plan and the failsafe team descent (pure)."""

import math

import numpy as np
import pytest

from gcs.core.mission import DescentPlan, LandBraking, LostLanding, MissionPlan, Phase, lowest_point
from sim_backend.px4_model import VerticalSmoother
from tests.conftest import circle, mission_timing

GROUND = (0.0, 0.8, 0.0)
TRACK = circle(center_y_m=0.0, center_z_m=2.5, radius_m=1.0, omega_radps=1.0)


def sample(traj, t0, t1, dt=0.01):
    ts = np.arange(t0, t1, dt)
    refs = [traj.at(t) for t in ts]
    return ts, np.array([r.p_W_m for r in refs]), np.array([r.v_W_mps for r in refs])


def test_plan_runs_through_every_phase_and_ends_on_the_ground():
    plan = MissionPlan(GROUND, TRACK, 10.0, mission_timing(track_s=5.0))
    seen = [plan.step(t, box_lifted=True).phase for t in np.arange(10.0, 60.0, 0.1)]
    order = list(dict.fromkeys(seen))
    assert order == [
        Phase.TAKE_UP_SLACK,
        Phase.LIFT,
        Phase.TRANSFER,
        Phase.TRACK,
        Phase.RETURN,
        Phase.SET_DOWN,
        Phase.RELEASE,
        Phase.LAND,
    ]
    end = plan.reference.at(59.0).p_W_m
    assert end[1] == pytest.approx(GROUND[1] - 0.01)
    # Adaptation is frozen until the box is off the ground.
    assert not plan.step(plan.starts[Phase.LIFT] + 3.0, box_lifted=False).adapt


@pytest.mark.parametrize("t_fail", [22.0, 24.3, 26.9])
def test_descent_is_smooth_bounded_and_sets_the_box_down(t_fail):
    plan = MissionPlan(GROUND, TRACK, 0.0, mission_timing(track_s=20.0))
    d = DescentPlan(plan.reference, t_fail, GROUND, lifted=True, scale0=1.0, speed_mps=0.7, release_s=2.0)
    before, now = plan.reference.at(t_fail), d.reference.at(t_fail)
    np.testing.assert_allclose(now.p_W_m, before.p_W_m, atol=1e-9)  # no jump in position ...
    np.testing.assert_allclose(now.v_W_mps, before.v_W_mps, atol=1e-9)  # ... nor velocity
    ts, p, v = sample(d.reference, t_fail, d.release_start_s + 1.0)
    assert (-v[:, 1]).max() <= 0.7 * 1.02 + max(0.0, -before.v_W_mps[1])  # never faster down than asked
    assert p[:, 1].min() >= GROUND[1] - 0.01 - 1e-6  # never below the resting pose
    assert np.abs(np.diff(p, axis=0)).max() < 0.02  # continuous at 100 Hz
    assert p[-1, 1] == pytest.approx(GROUND[1] - 0.01, abs=1e-9) and np.abs(v[-1]).max() < 1e-9
    assert [d.step(t).phase for t in (t_fail + 0.1, d.release_start_s + 0.1, d.land_start_s + 0.1)] == [
        Phase.DESCEND,
        Phase.RELEASE,
        Phase.LAND,
    ]
    assert d.step(d.release_start_s + 1.0).tension_scale == pytest.approx(0.5)


@pytest.mark.parametrize("vz_mps", [0.85, 0.0, -0.4])
def test_descent_flies_in_formation_with_a_lost_vehicles_landing(vz_mps):
    """The lost vehicle flies our last setpoint until PX4 switches it to Land at 25.5 s (so the box
    flies the plan on), then PX4's smoother brakes it onto the landing speed and it descends: once
    both have braked, the box reference is on the vehicle's path (less its offset), within 2 cm (the
    smoother ends its braking a little early)."""
    plan = MissionPlan(GROUND, TRACK, 0.0, mission_timing(track_s=20.0))
    through = LostLanding(-0.4, 3.0, 25.5, vz_mps)  # where the box must be when the vehicle starts landing
    d = DescentPlan(
        plan.reference, 25.0, GROUND, lifted=True, scale0=1.0, speed_mps=0.7, release_s=2.0, through=through
    )
    np.testing.assert_allclose(d.reference.at(25.3).p_W_m, plan.reference.at(25.3).p_W_m, atol=1e-12)
    vehicle, t, dt = VerticalSmoother(3.0, vz_mps), 25.5, 0.001  # PX4-like Land in the emulator
    while t < 28.0 - 1e-9:
        vehicle.step(-0.7, dt, 4.0, 4.0, 3.0)
        t += dt
        if t > 25.5 + max(1.0, LandBraking().duration_s(vz_mps, -0.7)):
            r = d.reference.at(t)
            assert abs(r.p_W_m[0] + 0.4) < 1e-9 and r.p_W_m[1] == pytest.approx(vehicle.z_m, abs=0.02), t


def test_descent_before_lift_off_only_releases():
    plan = MissionPlan(GROUND, TRACK, 0.0, mission_timing())
    d = DescentPlan(plan.reference, 1.0, GROUND, lifted=False, scale0=0.15, speed_mps=0.7, release_s=2.0)
    assert d.step(1.0).phase is Phase.RELEASE and d.step(1.0).tension_scale == pytest.approx(0.15)
    assert d.step(3.1).phase is Phase.LAND
    assert math.isclose(d.reference.at(2.0).p_W_m[1], plan.reference.at(1.0).p_W_m[1])


@pytest.mark.parametrize("omega", [1.0, 1.5])
@pytest.mark.parametrize("transfer_s", [5.0, 8.0, 10.0])
def test_the_plan_never_goes_below_the_hover_point_before_set_down(omega, transfer_s):
    """The transfer and the return blend between the hover point and the moving circle: never below
    the lower of the two. The quintic they replaced dipped to z = 0.65 m (1.5 rad/s), 0.56 m and
    0.19 m (1 rad/s, 8 and 10 s) with the box resting at 0.8 m: into the ground."""
    hover_z = GROUND[1] + mission_timing().lift_height_m
    track = circle(center_y_m=0.0, center_z_m=2.5, radius_m=1.0, omega_radps=omega)
    plan = MissionPlan(GROUND, track, 3.0, mission_timing(transfer_s=transfer_s, track_s=10.0))
    z_min, t_min = lowest_point(plan)
    assert z_min >= GROUND[1] - 1e-12 and plan.t_start_s <= t_min < plan.starts[Phase.SET_DOWN]
    assert plan.reference.at(t_min).p_W_m[1] == z_min
    assert lowest_point(plan, Phase.TRANSFER)[0] == pytest.approx(GROUND[1])  # on the ground until lifted
    # Independently, densely: from lift-off's end to set-down, never below the hover point.
    ts = np.arange(plan.starts[Phase.TRANSFER], plan.starts[Phase.SET_DOWN], 0.002)
    assert min(plan.reference.floats(t)[1] for t in ts) >= hover_z - 1e-12


def test_lowest_point_finds_a_plan_that_flies_into_the_ground():
    low = circle(center_y_m=0.0, center_z_m=1.0, radius_m=1.0, omega_radps=1.0)  # bottom at z = 0
    plan = MissionPlan(GROUND, low, 0.0, mission_timing(track_s=10.0))
    z_min, t_min = lowest_point(plan, dt_s=0.01)
    assert z_min == pytest.approx(0.0, abs=1e-3) and plan.starts[Phase.TRACK] <= t_min < plan.starts[Phase.RETURN]


@pytest.mark.parametrize("omega", [1.0, 1.5])
def test_descent_from_any_moment_stays_above_the_ground_and_within_its_speed(omega):
    """A failsafe at any moment of the flight, down to the end of the set-down: the descent never
    goes below the resting pose (the quintic dipped up to 0.47 m below it from low failures: its line
    started below the ground), never faster down than asked (or than the reference was already
    going), and ends at rest."""
    track = circle(center_y_m=0.0, center_z_m=2.5, radius_m=1.0, omega_radps=omega)
    plan = MissionPlan(GROUND, track, 0.0, mission_timing(track_s=8.0))
    rest_z = GROUND[1] - 0.01
    for t_fail in np.arange(plan.starts[Phase.LIFT] + 2.05, plan.starts[Phase.RELEASE], 0.25):
        d = DescentPlan(plan.reference, t_fail, GROUND, lifted=True, scale0=1.0, speed_mps=0.7, release_s=2.0)
        before = plan.reference.at(t_fail)
        _, p, v = sample(d.reference, t_fail, d.release_start_s + 0.5, dt=0.02)
        assert p[:, 1].min() >= rest_z - 1e-9, t_fail
        assert (-v[:, 1]).max() <= 0.7 * 1.01 + max(0.0, -before.v_W_mps[1]), t_fail
        assert p[-1, 1] == pytest.approx(rest_z, abs=1e-9) and np.abs(v[-1]).max() < 1e-9


def test_descent_stays_in_formation_with_a_lost_vehicle_however_low():
    """A line through the lost vehicle's landing point that reaches the ground early is still followed
    (formation first): the box goes straight to its resting height there, never below it."""
    plan = MissionPlan(GROUND, TRACK, 0.0, mission_timing(track_s=20.0))
    through = LostLanding(0.3, 1.0, 25.0)  # at t1 = 26 the line would be at 0.3 m, under the ground
    d = DescentPlan(
        plan.reference, 25.0, GROUND, lifted=True, scale0=1.0, speed_mps=0.7, release_s=2.0, through=through
    )
    _, p, _ = sample(d.reference, 26.0, d.release_start_s + 0.5)
    assert p[:, 1].min() >= GROUND[1] - 0.01 - 1e-9
    np.testing.assert_allclose(p[-1], [0.3, GROUND[1] - 0.01], atol=1e-9)
