"""A quadrotor flown by rotor commands, as PX4 over HIL will fly it: hover, torques with PX4's signs,
tilted flight in W, the ground's hold, and the plant's vehicles carried by four of them."""

import dataclasses
import math

import numpy as np
import pytest

from gcs.config import load_config
from gcs.core.frames import frd_to_ned, ned_to_w, planar_angle_to_q_ned_frd, w_to_ned
from sim_backend.airframe import parse_airframe
from sim_backend.experiments import ground_plant_state, plant_params_of
from sim_backend.plant import Plant, PlantState
from sim_backend.quadrotor import QuadrotorBody, QuadrotorParams, clip_command
from sim_backend.quadrotor_team import QuadrotorTeam
from tests.conftest import ROOT
from tests.unit.test_airframe import IRIS

GEOMETRY = parse_airframe(IRIS)
PARAMS = plant_params_of(load_config(ROOT / "configs/full_exp2.toml"))
VEHICLE = PARAMS.vehicles[0]
G = PARAMS.gravity_mps2
WEIGHT_N = VEHICLE.mass_kg * G
HOVER = VEHICLE.thr_hover


def body_params(**changes) -> QuadrotorParams:
    v = VEHICLE
    return QuadrotorParams(v.mass_kg, v.inertia_kgm2, v.thr_hover, v.motor_tau_s, G, GEOMETRY, **changes)


def px4_moment_FRD(thrusts_N) -> np.ndarray:
    """ActuatorEffectivenessRotors, written out: sum of p_i x (a T_i) - KM_i T_i a, a = (0, 0, -1)."""
    a = np.array([0.0, 0.0, -1.0])
    return sum(np.cross(r.p_FRD_m, a) * t - r.km_m * t * a for r, t in zip(GEOMETRY.rotors, thrusts_N))


def hover_plant(heights_m=(0.3, 0.3, 0.3, 0.3)) -> Plant:
    """The box on the ground, each vehicle ``heights_m`` above its landed place: its cable slack."""
    st = ground_plant_state(PARAMS)
    for v, h in zip(st.vehicles, heights_m):
        v[1] += h
        v[6] = WEIGHT_N
    return Plant(PARAMS, st)


def test_hover_at_thr_hover_on_all_rotors_holds_for_5_s():
    plant = hover_plant()
    team = QuadrotorTeam.of_plant(plant, GEOMETRY)
    start = [plant.vehicle_3d(j).p_W_m for j in range(4)]
    for j in range(4):
        team.set_commands(j, [HOVER] * 4)
    team.advance(5000)
    assert plant.state.tension_N == [0.0, 0.0]
    for j, body in enumerate(team.bodies):
        v = plant.vehicle_3d(j)
        assert np.allclose(v.p_W_m, start[j], atol=1e-6), (j, v.p_W_m, start[j])
        assert np.allclose(v.v_W_mps, 0.0, atol=1e-6)
        assert np.allclose(body.q_NB, (1.0, 0.0, 0.0, 0.0), atol=1e-9)
        assert np.allclose(body.omega_B_radps, 0.0, atol=1e-9)
        assert body.thrust_N == pytest.approx(WEIGHT_N, rel=1e-12)
        assert v.gear_normal_N == 0.0 and not v.on_ground


@pytest.mark.parametrize(
    "rotors, axis, sign",
    [
        ((1, 2), 0, +1),  # the left rotors (PY < 0) up: a positive roll, FRD: rolls right
        ((0, 3), 0, -1),  # the right rotors up: rolls left
        ((0, 2), 1, +1),  # the front rotors (PX > 0) up: a positive pitch, nose up
        ((0, 1), 2, +1),  # the rotors with KM > 0 up: a positive yaw, nose right
    ],
)
def test_a_differential_command_gives_the_angular_acceleration_px4_predicts(rotors, axis, sign):
    p = body_params(rot_drag_Nms=0.0)
    u = [HOVER + (0.1 if i in rotors else -0.1) for i in range(4)]
    thrusts = [x * p.thrust_max_N for x in u]
    body = QuadrotorBody(p, rotor_thrust_N=thrusts)
    body.set_commands(u)
    dt = 1e-4
    body.step(dt)
    J = np.array([1.0, 1.0, 2.0]) * VEHICLE.inertia_kgm2
    expected = px4_moment_FRD(thrusts) / J
    got = np.array(body.omega_B_radps) / dt
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
    assert math.copysign(1.0, got[axis]) == sign and abs(got[axis]) > 1.0


def test_rolling_right_and_pitching_up_accelerate_east_and_south_in_w():
    """Tilted hover: thrust weight / cos(tilt) along the tilted axis, no moment (equal rotors)."""
    tilt = 0.1
    for q_NB, expected_dir in (
        ((math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0), (0.0, 1.0, 0.0)),  # roll right: east, +y
        ((math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0), (-1.0, 0.0, 0.0)),  # pitch up: south, -north
    ):
        plant = hover_plant()
        u = HOVER / math.cos(tilt)
        thrust_each = u * body_params().thrust_max_N
        bodies = [QuadrotorBody(body_params(), q_NB, rotor_thrust_N=[thrust_each] * 4) for _ in range(4)]
        team = QuadrotorTeam(plant, bodies)
        for j in range(4):
            team.set_commands(j, [u] * 4)
        team.advance(200)
        horizontal = G * math.tan(tilt)
        for j in range(4):
            v = plant.vehicle_3d(j)
            np.testing.assert_allclose(v.a_W_mps2, np.array(expected_dir) * horizontal, atol=1e-6)
            np.testing.assert_allclose(v.v_W_mps, np.array(expected_dir) * horizontal * 0.2, atol=1e-4)
        np.testing.assert_allclose(team.bodies[0].q_NB, q_NB, atol=1e-9)


def test_on_the_ground_below_weight_the_gear_holds_it_level_and_still():
    st = ground_plant_state(PARAMS)
    plant = Plant(PARAMS, st)
    team = QuadrotorTeam.of_plant(plant, GEOMETRY)
    team.set_commands(0, [0.3, 0.0, 0.0, 0.3])  # a hard roll left at half the weight
    team.advance(500)
    v = plant.vehicle_3d(0)
    assert v.on_ground and v.gear_normal_N == pytest.approx(WEIGHT_N - team.bodies[0].thrust_N, rel=0.01)
    assert team.bodies[0].held_by_ground
    assert team.bodies[0].q_NB == (1.0, 0.0, 0.0, 0.0) and team.bodies[0].omega_B_radps == (0.0, 0.0, 0.0)
    assert np.allclose(v.a_W_mps2, 0.0, atol=1e-3)  # what an accelerometer at rest sees, plus gravity
    team.set_commands(0, [1.0, 0.3, 0.3, 1.0])  # above the weight: it rolls left off the ground
    team.advance(100)
    assert not team.bodies[0].held_by_ground and team.bodies[0].omega_B_radps[0] < -1.0


def test_commands_are_clipped_and_nan_is_zero():
    assert [clip_command(u) for u in (-0.5, 0.0, 0.4, 1.0, 1.7, math.nan, math.inf, -math.inf)] == [
        0.0,
        0.0,
        0.4,
        1.0,
        1.0,
        0.0,
        1.0,
        0.0,
    ]
    body = QuadrotorBody(body_params())
    body.set_commands([math.nan, 2.0, -1.0, 0.5])
    assert body.commands == [0.0, 1.0, 0.0, 0.5]
    with pytest.raises(ValueError, match="3 rotor commands for 4 rotors"):
        body.set_commands([0.5] * 3)


def test_frames_helpers_round_trip_and_rotate_like_the_matrix():
    assert w_to_ned(*ned_to_w(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    assert ned_to_w(1.0, 2.0, 3.0) == (1.0, 2.0, -3.0)
    q = planar_angle_to_q_ned_frd(0.3)  # planar phi: thrust axis b3 = [-sin phi, cos phi] in (y, z)
    b3 = ned_to_w(*frd_to_ned(q, (0.0, 0.0, -1.0)))
    np.testing.assert_allclose(b3, (0.0, -math.sin(0.3), math.cos(0.3)), atol=1e-15)


# The edges' cones widened by friction: a vertical pull lies on the bare cone's border, where round-off
# decides whether the cable slips.
LIFT_PARAMS = dataclasses.replace(PARAMS, friction_angle_deg=20.0)


def lifting_state(lift_gap_m: float) -> PlantState:
    """The box on the ground; each vehicle above its edge's end, ``lift_gap_m`` short of taut."""
    st = ground_plant_state(PARAMS)
    box_y, box_z = st.box[0], st.box[1]
    for j, v in enumerate(st.vehicles):
        i = j % 2
        py, pz = PARAMS.contacts[i].p_B_m
        cable = PARAMS.cables[i]
        seg = 0.5 * (cable.length_m - PARAMS.box_depth_m) - lift_gap_m
        v[0], v[1] = box_y + py, box_z + pz + math.sqrt(seg * seg - cable.x_offset_m**2)
        v[6] = WEIGHT_N
    return st


def test_two_vehicles_flown_by_rotors_and_two_onboard_lift_the_box():
    """Robot 1's vehicles flown by rotor commands, robot 2's by their onboard loop: the box rises on
    both cables, each at about its share of the box's weight, and the constraint's north force is
    zero by symmetry."""
    from gcs.core.thrust import ThrustModel
    from gcs.core.types import VehicleSetpoint

    plant = Plant(LIFT_PARAMS, lifting_state(0.02))
    share_N = 1.3 * plant.mass_kg * G / 4  # a bit more than each vehicle's share of the box
    team_bodies = {}
    for j in (0, 2):
        thrust_each = (WEIGHT_N + share_N) / 4
        body = QuadrotorBody(body_params(), rotor_thrust_N=[WEIGHT_N / 4] * 4)
        body.set_commands([thrust_each / body.params.thrust_max_N] * 4)
        team_bodies[j] = body
        plant.fly_externally(j)
    model = ThrustModel(VEHICLE.mass_kg, HOVER, G)
    for j in (1, 3):
        plant.set_setpoint(j, VehicleSetpoint(planar_angle_to_q_ned_frd(0.0), model.to_norm(WEIGHT_N + share_N)))
    z0 = plant.state.box[1]
    tensions = []
    for k in range(2000):
        for j, body in team_bodies.items():
            body.step(plant.dt_s, plant.gear_normal_N(j) > 0.0)
            plant.set_thrust(j, body.thrust_N, body.b3_W, body.roll_rate_radps())
        plant.step()
        if k >= 1500:
            tensions.append(plant.state.tension_N)
            assert abs(plant.box_constraint().north_force_N) < 1e-9
    assert plant.state.attached == [True, True]
    assert plant.state.box[1] > z0 + 0.05  # off the ground and rising
    mean = np.mean(tensions, axis=0)
    for i in range(2):
        cos_x = math.sqrt(0.75**2 - PARAMS.cables[i].x_offset_m ** 2) / 0.75
        hang_N = plant.mass_kg * G / 4 / cos_x  # each segment's tension holding the box still
        assert 0.9 * hang_N < mean[i] < 1.5 * hang_N, (i, mean[i], hang_N)


def test_the_constraint_holds_the_north_pull_of_a_vehicle_that_moves_north():
    plant = Plant(LIFT_PARAMS, lifting_state(0.0))
    team = QuadrotorTeam.of_plant(plant, GEOMETRY)
    share_N = plant.mass_kg * G / 4
    u = (WEIGHT_N + share_N) / 4 / team.bodies[0].params.thrust_max_N
    for j in range(4):
        team.set_commands(j, [u] * 4)
    team.advance(300)
    c = plant.box_constraint()
    assert max(abs(c.north_force_N), abs(c.moment_y_Nm), abs(c.moment_z_Nm)) < 1e-9
    x0 = plant.vehicle_3d(1).p_W_m[0]
    tilt = 0.15  # robot 2's front vehicle pitches nose down: its thrust tilts north
    team.bodies[1].q_NB = (math.cos(-tilt / 2), 0.0, math.sin(-tilt / 2), 0.0)
    team.advance(300)
    assert plant.vehicle_3d(1).p_W_m[0] > x0 + 0.005
    c = plant.box_constraint()
    assert c.north_force_N > 0.01  # the cable pulls the box north, towards the vehicle
    # Robot 2's edge is west of the centre: a pull north there turns the box clockwise seen from above.
    assert c.moment_z_Nm < -1e-3
    assert c.max_north_force_N >= c.north_force_N
