"""The full plant: energy, ground contact, edge slip, thrust and the onboard attitude loop."""

import dataclasses
import math

import numpy as np
import pytest

from gcs.config import VehicleConfig
from gcs.core.frames import planar_angle_to_q_ned_frd, q_ned_frd_to_planar_angle, thrust_axis
from gcs.core.thrust import ThrustModel
from gcs.core.types import BoxState, VehicleSetpoint, VehicleState
from sim_backend.experiments import plant_params_of
from sim_backend.plant import CableParams, ContactParams, Plant, PlantParams, PlantState, VehicleParams
from tests.conftest import paper_exp1

CONTACTS = (ContactParams((0.5, -0.75), (90.0, 180.0)), ContactParams((-0.5, -0.75), (0.0, 90.0)))


def vehicle_params(**changes) -> VehicleParams:
    """[vehicle]'s defaults (gcs.config.VehicleConfig) through plant_params_of, with ``changes`` in its fields."""
    vehicle = plant_params_of(paper_exp1().model_copy(update={"vehicle": VehicleConfig()})).vehicles[0]
    return dataclasses.replace(vehicle, **changes)


def params(gravity=9.81, damping=10.0, ground_z=-10.0, **vehicle):
    return PlantParams(
        0.1,
        0.1,
        1.5,
        1.0,
        CONTACTS,
        (CableParams(2.5, 2000.0, damping, 0.0),) * 2,
        (vehicle_params(**vehicle),) * 4,
        friction_angle_deg=0.0,
        gravity_mps2=gravity,
        ground_z_m=ground_z,
        ground_friction=0.6,
    )


def vehicles_on_cables(box_yz=(0.0, 0.0), stretch_m=0.0, angles_deg=(130.0, 50.0)):
    """Vehicles of each robot at distance 0.75 + stretch/2 from its contact, along the given angles."""
    out = [None] * 4
    for i, (contact, ang) in enumerate(zip(((0.5, -0.75), (-0.5, -0.75)), angles_deg)):
        d = 0.75 + 0.5 * stretch_m
        pos = np.array(box_yz) + contact + d * np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
        for j in (i, i + 2):
            out[j] = [pos[0], pos[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    return out


def energy(plant: Plant) -> float:
    p, st = plant.params, plant.state
    b = st.box
    e = 0.5 * plant.mass_kg * (b[3] ** 2 + b[4] ** 2) + 0.5 * p.box_inertia_kgm2 * b[5] ** 2
    for j, v in enumerate(st.vehicles):
        e += 0.5 * p.vehicles[j].mass_kg * (v[3] ** 2 + v[4] ** 2) + 0.5 * p.vehicles[j].inertia_kgm2 * v[5] ** 2
    for i in range(2):
        T = st.tension_N[i]
        e += 0.5 * T * T / p.cables[i].stiffness_Npm
    return e


def run_energy(plant: Plant, steps: int) -> tuple[float, np.ndarray]:
    plant.step()
    e0 = energy(plant)
    out = []
    for _ in range(steps):
        plant.step()
        out.append(energy(plant))
    return e0, np.array(out)


def test_undamped_stretched_cable_keeps_its_energy():
    """Velocity Verlet at 1 kHz: the stretched cable springs the bodies apart (400 rad/s on the box)
    and goes slack; the energy moves from the cable into motion and stays within a few per cent."""
    plant = Plant(params(gravity=0.0, damping=0.0), PlantState(0.0, [0.0] * 6, vehicles_on_cables(stretch_m=0.004)))
    e0, energies = run_energy(plant, 1000)
    assert e0 > 1e-2
    assert np.max(np.abs(energies - e0)) < 0.03 * e0
    assert plant.state.attached == [True, True] and all(np.isfinite(plant.state.box))


def test_damping_never_adds_energy():
    plant = Plant(params(gravity=0.0, damping=10.0), PlantState(0.0, [0.0] * 6, vehicles_on_cables(stretch_m=0.004)))
    e0, energies = run_energy(plant, 1000)
    assert energies[-1] < 0.9 * e0
    assert np.all(np.diff(energies) <= 1e-9 * e0)


def test_box_rests_on_the_ground_and_lifts_off_when_pulled_up():
    p = params(ground_z=-0.75)  # the box's bottom face exactly on the ground
    plant = Plant(p, PlantState(0.0, [0.0] * 6, vehicles_on_cables(stretch_m=-0.05)))  # slack cables
    for _ in range(1000):
        plant.step()
    y, z = plant.state.box[:2]
    assert abs(y) < 1e-3 and -0.01 < z < 0.0  # resting, a few mm of penetration at most
    plant.set_wind((0.3, 0.0))  # a sideways push below friction (0.6 x 0.98 N): it stays
    for _ in range(500):
        plant.step()
    assert abs(plant.state.box[0]) < 0.005
    plant.set_wind((0.0, 2.0))  # an upward pull above the weight: it lifts off
    for _ in range(500):
        plant.step()
    assert plant.state.box[1] > 0.1


def test_a_pull_outside_the_edge_cone_releases_the_cable():
    # Robot 1 pulls up-right (60 deg): outside its bottom-right edge's 90-180 deg cone.
    plant = Plant(
        params(gravity=0.0), PlantState(0.0, [0.0] * 6, vehicles_on_cables(stretch_m=0.002, angles_deg=(60.0, 50.0)))
    )
    plant.step()
    assert plant.state.attached == [False, True]
    assert any("cable 1 slipped" in text for _, text in plant.events)
    for _ in range(10):
        plant.step()
    assert plant.state.tension_N[0] == 0.0


def test_friction_angle_widens_the_edge_cone():
    p = dataclasses.replace(params(gravity=0.0), friction_angle_deg=35.0)
    plant = Plant(p, PlantState(0.0, [0.0] * 6, vehicles_on_cables(stretch_m=0.002, angles_deg=(60.0, 50.0))))
    plant.step()
    assert plant.state.attached == [True, True]


def hover_plant(**vehicle) -> Plant:
    """Free vehicles, level, motors at hover force."""
    p = params(**vehicle)
    vs = vehicles_on_cables(stretch_m=-1.1)
    hover = p.vehicles[0].mass_kg * p.gravity_mps2
    for v in vs:
        v[6] = hover
    # The box far away and both cables already free: the vehicles fly on their own.
    return Plant(p, PlantState(0.0, [0.0, -20.0, 0.0, 0.0, 0.0, 0.0], vs, attached=[False, False]))


def test_hover_thrust_holds_altitude():
    plant = hover_plant()
    z0 = plant.state.vehicles[0][1]
    sp = VehicleSetpoint(planar_angle_to_q_ned_frd(0.0), plant.params.vehicles[0].thr_hover)
    for j in range(4):
        plant.set_setpoint(j, sp)
    for _ in range(2000):
        plant.step()
    assert abs(plant.state.vehicles[0][1] - z0) < 1e-6


@pytest.mark.parametrize("roll_p, settle_s", [(12.0, 0.35), (6.5, 0.6)])
def test_attitude_step_response_follows_mc_roll_p(roll_p, settle_s):
    """A 10 deg tilt step settles to 1 deg faster with PX4's maximum MC_ROLL_P than with its default."""
    plant = hover_plant(mc_roll_p=roll_p)
    target = math.radians(10.0)
    for j in range(4):
        plant.set_setpoint(j, VehicleSetpoint(planar_angle_to_q_ned_frd(target), 0.5))
    settled = None
    for k in range(1000):
        plant.step()
        err = abs(plant.state.vehicles[0][2] - target)
        if err > math.radians(1.0):
            settled = None
        elif settled is None:
            settled = (k + 1) * plant.dt_s
    assert settled is not None and settled < settle_s
    # and the vehicle accelerates towards -y, as a positive planar tilt should
    assert plant.state.vehicles[0][3] < 0


def test_quaternion_and_thrust_axis_agree():
    for phi in (-1.0, -0.2, 0.0, 0.3, 1.2):
        q = planar_angle_to_q_ned_frd(phi)
        assert q_ned_frd_to_planar_angle(q) == pytest.approx(phi)
        w, x, _, _ = q
        # Body -z (FRD) in NED for a roll about north: (0, 2wx, -(w^2 - x^2)); plant (y, z) = (east, -down).
        east, down = 2 * w * x, -(w * w - x * x)
        assert np.allclose((east, -down), thrust_axis(phi))


def test_thrust_model_round_trip_and_saturation():
    tm = ThrustModel(0.5, 0.5, 9.81)
    assert tm.to_newtons(0.5) == pytest.approx(0.5 * 9.81)
    assert tm.to_norm(tm.to_newtons(0.37)) == pytest.approx(0.37)
    assert tm.to_norm(100.0) == 1.0 and tm.to_newtons(2.0) == pytest.approx(tm.max_force_N)


def test_measured_states_are_the_state_then_and_stay_so():
    """box_state / vehicle_state give the plant's state at that step as the constructors would, and
    keep it (read-only) while the plant steps on. Compared exactly: they copy floats, no arithmetic."""
    plant = hover_plant()
    before = [plant.box_state(), *(plant.vehicle_state(j) for j in range(4))]
    st = plant.state
    y, z, th, vy, vz, om = st.box
    expected = [BoxState(st.t_s, (y, z), th, (vy, vz), om)]
    expected += [VehicleState(st.t_s, (v[0], v[1]), (v[3], v[4]), v[2], v[5]) for v in st.vehicles]
    for _ in range(10):
        plant.step()
    after = plant.vehicle_state(0)
    assert after.t_s > before[1].t_s and after.p_W_m.tolist() != before[1].p_W_m.tolist()
    for got, want in zip(before, expected):
        for name in (
            "t_s",
            "p_W_m",
            "v_W_mps",
            "theta_rad" if isinstance(want, BoxState) else "phi_rad",
            "omega_radps",
        ):
            a, b = getattr(got, name), getattr(want, name)
            assert (a.tolist() == b.tolist() and not a.flags.writeable) if isinstance(b, np.ndarray) else a == b, name
