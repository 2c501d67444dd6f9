"""The simulation's fast paths give what the plain ones give, to round-off.

Each test runs a fast path beside a slow but obvious one: the plant advanced many steps per call
against one step per call, the plant's compiled inner loop against the same loop in CPython, the
closed loop stepped between control events against a loop that steps the plant once per iteration
and checks everything every step, values built by ``from_floats`` against their constructors, the
nominal path's tensions against a full allocation. Numbers are compared within ``RTOL``/``ATOL``,
so that an algebraically equal change to either path passes; text, setpoints and events exactly.
(tests/unit/test_reference_runs.py compares short runs against stored ones, bench/compare_full.py
whole `simulate --plant full` runs against another revision.)
"""

import collections
import dataclasses
import math
import random

import numpy as np
import pytest

from gcs.build import allocation_settings, build_controller, build_layer, cones_of, trajectory_of
from gcs.config import load_config
from gcs.core.control.allocation import PseudoInverseAllocator
from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.control.allocation_osqp import OsqpAllocator
from gcs.core.control.geometry import ADAPTIVE_MAP, wrench_matrix
from gcs.core.control.lead import aimed
from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.types import BoxState, Reference, VehicleSetpoint, VehicleState
from sim_backend import plant_jit, plant_kernel
from sim_backend.experiments import full_events, ground_plant_state, initial_plant_state, plant_params_of
from sim_backend.full_log import FULL_LOG_COLUMNS, FullLog
from sim_backend.full_sim import FullSimSettings, run_full
from sim_backend.plant import Plant, PlantState
from tests.conftest import ROOT

WALL_CLOCK_COLUMNS = {"alloc_solve_us"}
# Two paths that compute the same thing in another order differ by round-off, which the stiff plant
# amplifies: a 1-ulp change of the state grows to at most 3e-11 over these tests' 1000 steps
# (measured). The absolute floor, in the state's SI units (m, m/s, rad, N), covers values near zero.
RTOL, ATOL = 1e-9, 1e-9


def config(n: int, **updates):
    cfg = load_config(ROOT / f"configs/full_exp{n}.toml")
    return cfg.model_copy(update=updates) if updates else cfg


def assert_close(got, want, what: str = "") -> None:
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=what)


def assert_same_events(got, want, what: str = "") -> None:
    assert [text for _, text in got] == [text for _, text in want], what
    assert_close([t for t, _ in got], [t for t, _ in want], what)


def assert_same_plant(got: Plant, want: Plant, what: str = "") -> None:
    """Everything the plant carries from one step to the next: its state, setpoints and events."""
    assert_close(got._s, want._s, what)
    assert [o.setpoint for o in got.onboard] == [o.setpoint for o in want.onboard], what
    assert_same_events(got.events, want.events, what)


def hovering_plant(n: int) -> Plant:
    cfg = config(n)
    params = plant_params_of(cfg)
    layer = build_layer(cfg, cfg.runs[0], build_controller(cfg, cfg.runs[0]))
    return Plant(params, initial_plant_state(cfg, params, layer, trajectory_of(cfg)))


def landed_plant() -> Plant:
    params = plant_params_of(config(2))
    return Plant(params, ground_plant_state(params))


INPUTS = {  # at step k: a change both plants receive between steps
    200: lambda p: p.set_mass(0.3),
    333: lambda p: p.set_wind((0.4, -0.2)),
    450: lambda p: p.set_vehicle_param(1, mc_roll_p=6.5),
    600: lambda p: p.lose_thrust(2),
    700: lambda p: p.clear_setpoint(0),
}


@pytest.mark.parametrize(
    "make, thrust, expected_event",
    [
        (lambda: hovering_plant(3), (0.45, 0.6), "lost thrust"),  # taut cables, true contacts off the nominal ones
        (landed_plant, (0.5, 0.75), "lost thrust"),  # box and vehicles on the ground: contacts, stiction, lift-off
        (lambda: hovering_plant(1), (0.2, 0.9), "slipped off its edge"),  # wild setpoints: cables come free
    ],
)
def test_advancing_many_steps_per_call_equals_one_step_per_call(make, thrust, expected_event):
    stepped, advanced = make(), make()
    rnd = random.Random(1)
    k = 0
    while k < 1000:
        if k % 10 == 0:  # new setpoints, as the GCS sends them
            for j in range(4):
                sp = VehicleSetpoint(planar_angle_to_q_ned_frd(rnd.uniform(-0.4, 0.4)), rnd.uniform(*thrust))
                stepped.set_setpoint(j, sp)
                advanced.set_setpoint(j, sp)
        chunk = min(rnd.randint(1, 9), 10 - k % 10, *(s - k for s in INPUTS if s > k))
        for _ in range(chunk):
            stepped.step()
        advanced.advance(chunk)
        k += chunk
        if k in INPUTS:
            INPUTS[k](stepped)
            INPUTS[k](advanced)
        assert_same_plant(advanced, stepped, f"after step {k}")
    assert any(expected_event in text for _, text in stepped.events)


def test_numpy_scalars_in_the_initial_state_change_nothing():
    """Plant copies its state into float64 arrays: numpy scalars in the given state give the same run."""
    floats = hovering_plant(2)
    st = floats.state
    as_numpy = PlantState(
        st.t_s,
        [np.float64(x) for x in st.box],
        [[np.float64(x) for x in v] for v in st.vehicles],
        contact_p_B_m=st.contact_p_B_m,
    )
    from_numpy = Plant(floats.params, as_numpy)
    for p in (floats, from_numpy):
        for j in range(4):
            p.set_setpoint(j, VehicleSetpoint(planar_angle_to_q_ned_frd(0.1), 0.55))
        p.advance(300)
    assert_same_plant(from_numpy, floats)


@pytest.mark.skipif(not plant_jit.COMPILED, reason="numba not installed (or CATENARY_PLANT_PURE=1)")
def test_compiled_plant_equals_the_plant_in_cpython():
    """The numba-compiled inner loop against the same loop in CPython, over a take-off from the
    ground (box and vehicles in contact, stiction) with wild setpoints until both cables slip off."""
    compiled, pure = landed_plant(), landed_plant()
    pure._kernel = plant_kernel.run_on_lists
    rnd = random.Random(1)
    for k in range(0, 3000, 10):
        for j in range(4):
            sp = VehicleSetpoint(planar_angle_to_q_ned_frd(rnd.uniform(-0.6, 0.6)), rnd.uniform(0.5, 0.95))
            compiled.set_setpoint(j, sp)
            pure.set_setpoint(j, sp)
        if k in INPUTS:
            INPUTS[k](compiled)
            INPUTS[k](pure)
        compiled.step()
        compiled.advance(9)
        pure.step()
        pure.advance(9)
        assert_same_plant(compiled, pure, f"after step {k + 10}")
    assert sum("slipped off its edge" in text for _, text in pure.events) == 2


def thrust_from_above(rnd: random.Random, force_range_N=(3.0, 9.0)) -> tuple[float, tuple[float, float, float]]:
    """A random thrust (N) and axis b3 (W: north, y, z) up to 0.4 rad off vertical, in any direction."""
    tilt, heading = rnd.uniform(0.0, 0.4), rnd.uniform(-math.pi, math.pi)
    b3 = (math.sin(tilt) * math.cos(heading), math.sin(tilt) * math.sin(heading), math.cos(tilt))
    return rnd.uniform(*force_range_N), b3


@pytest.mark.skipif(not plant_jit.COMPILED, reason="numba not installed (or CATENARY_PLANT_PURE=1)")
def test_vehicles_flown_externally_compiled_advanced_and_in_cpython_agree():
    """Vehicles 1 and 4 flown externally (3-D: north motion, 3-D cables, gear friction in both
    horizontal directions) beside two onboard ones, from the ground until the cables slip: the compiled
    loop advancing ten steps per call, the same stepping once per call, and the loop in CPython."""
    plants = [landed_plant(), landed_plant(), landed_plant()]
    plants[2]._kernel = plant_kernel.run_on_lists
    for p in plants:
        p.fly_externally(0)
        p.fly_externally(3)
    rnd = random.Random(3)
    lifted = False
    for k in range(0, 3000, 10):
        inputs = [(*thrust_from_above(rnd), rnd.uniform(-1.0, 1.0)) for _ in (0, 3)]
        setpoints = [
            VehicleSetpoint(planar_angle_to_q_ned_frd(rnd.uniform(-0.6, 0.6)), rnd.uniform(0.5, 0.95)) for _ in (1, 2)
        ]
        for p in plants:
            for j, (force_N, b3, roll_rate) in zip((0, 3), inputs):
                p.set_thrust(j, force_N, b3, roll_rate)
            for j, sp in zip((1, 2), setpoints):
                p.set_setpoint(j, sp)
        plants[0].advance(10)
        for p in plants[1:]:
            for _ in range(10):
                p.step()
        assert_same_plant(plants[0], plants[1], f"advanced, after step {k + 10}")
        assert_same_plant(plants[2], plants[1], f"CPython, after step {k + 10}")
        lifted |= plants[1].vehicle_3d(0).gear_normal_N == 0.0
    assert lifted
    assert max(abs(plants[1].vehicle_3d(j).p_W_m[0]) for j in (0, 3)) > 0.8  # flown off their north
    assert plants[1].box_constraint().max_north_force_N > 0.0
    assert sum("slipped off its edge" in text for _, text in plants[1].events) >= 1


def run_step_by_step(name, plant, controller, layer, trajectory, cones, settings, events):
    """The closed loop as obviously as it goes: every step checks events, measurement, tick and
    setpoints, then advances the plant by one step; the trajectory is evaluated afresh each time."""
    every, delay, n_steps = settings.steps()
    ctrl_dt = every / settings.physics_rate_hz
    pending = sorted(events, key=lambda e: e.t_s)
    measurements, setpoints, log = collections.deque(), collections.deque(), FullLog(plant, layer, cones)
    latest = (plant.box_state(), [plant.vehicle_state(j) for j in range(4)])
    for k in range(n_steps + 1):
        t = plant.state.t_s
        while pending and pending[0].t_s <= t + 1e-9:
            pending.pop(0).apply(plant)
        if (k + delay) % every == 0:
            measurements.append((k + delay, plant.box_state(), [plant.vehicle_state(j) for j in range(4)]))
        if k % every == 0:
            while measurements and measurements[0][0] <= k:
                latest = measurements.popleft()[1:]
            box_m, veh_m = latest
            ref = trajectory.at(box_m.t_s)
            box_lead, ref_lead = aimed(trajectory, box_m, ref, layer.gains.lead_s)
            cmd = controller.tick(box_lead, ref_lead, ctrl_dt)
            layer.update_contacts(box_m, veh_m, ctrl_dt, ref)
            sps, refs = layer.setpoints(trajectory, box_m.t_s, cmd.allocation.tensions, box_lead, veh_m)
            setpoints.append((k + delay, sps))
            if k == 0:
                for j, sp in enumerate(sps):
                    plant.set_setpoint(j, sp)
        while setpoints and setpoints[0][0] <= k:
            for j, sp in enumerate(setpoints.popleft()[1]):
                plant.set_setpoint(j, sp)
        if k % every == 0:
            log.record(trajectory.at(t), cmd, refs)
        if k == n_steps:
            break
        plant.step()
    return log.columns(), plant.events


@pytest.mark.parametrize("n, event_t_s", [(3, None), (4, 0.2335)])
def test_closed_loop_equals_a_step_by_step_loop(n, event_t_s):
    """Exp. 3: adaptive law, OSQP, contact estimator. Exp. 4 with its mass step moved between two
    physics steps away from any control tick or progress report, where the fast loop only
    estimates from its time at which step it is due."""
    cfg = config(n)
    if event_t_s is not None:
        cfg = cfg.model_copy(update={"events": [e.model_copy(update={"t_s": event_t_s}) for e in cfg.events]})
    settings = FullSimSettings(0.5, cfg.sim.physics_rate_hz, cfg.gcs.control_rate_hz, cfg.gcs.delay_s)
    params = plant_params_of(cfg)
    logs = []
    for runner in (run_full, run_step_by_step):
        run = cfg.runs[0]
        controller = build_controller(cfg, run)
        layer = build_layer(cfg, run, controller)
        traj = trajectory_of(cfg)
        plant = Plant(params, initial_plant_state(cfg, params, layer, traj))
        logs.append(runner(run.name, plant, controller, layer, traj, cones_of(cfg), settings, full_events(cfg)))
    fast, (columns, events) = logs
    assert_same_events(fast.events, events)
    assert event_t_s is None or events
    for key in FULL_LOG_COLUMNS:
        if key not in WALL_CLOCK_COLUMNS:
            got, want = fast.columns[key], columns[key]
            if got.dtype == object:  # text
                assert got.tolist() == want.tolist(), key
            else:
                assert_close(got, want, key)


def test_from_floats_builds_the_same_values_as_the_constructors():
    """Exact equality: no arithmetic here, both hold the very floats they were given."""
    y, z, th, vy, vz, om, ay, az, al = 0.3, -1.2, 0.05, 0.7, -0.1, 0.02, 1.5, -0.4, 0.3
    pairs = [
        (BoxState.from_floats(1.0, y, z, th, vy, vz, om), BoxState(1.0, (y, z), th, (vy, vz), om)),
        (VehicleState.from_floats(1.0, y, z, vy, vz, th, om), VehicleState(1.0, (y, z), (vy, vz), th, om)),
        (
            Reference.from_floats(1.0, y, z, vy, vz, ay, az, th, om, al),
            Reference(1.0, (y, z), (vy, vz), (ay, az), th, om, al),
        ),
    ]
    for fast, plain in pairs:
        for f in dataclasses.fields(plain):
            a, b = getattr(fast, f.name), getattr(plain, f.name)
            if isinstance(b, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape and a.tolist() == b.tolist()
                assert not a.flags.writeable
                with pytest.raises(ValueError):
                    a[0] = 0.0
            else:
                assert a == b
        with pytest.raises(dataclasses.FrozenInstanceError):
            fast.t_s = 2.0


@pytest.mark.parametrize(
    "make",
    [
        lambda A, cones, s: ExactAllocator(A, cones, s),
        lambda A, cones, s: OsqpAllocator(A, cones, s),
        lambda A, cones, s: PseudoInverseAllocator(A),
    ],
)
def test_tensions_alone_are_those_of_a_full_allocation(make):
    cfg = config(2)
    cones, settings = cones_of(cfg), allocation_settings(cfg)
    rnd = random.Random(7)
    for A in (ADAPTIVE_MAP, wrench_matrix(np.array([0.5, -0.75]), np.array([-0.5, -0.75]))):
        full, alone = make(A, cones, settings), make(A, cones, settings)
        for _ in range(200):  # feasible and infeasible requests (the exact solver's relaxed path)
            w = np.array([rnd.uniform(-3, 3), rnd.uniform(-1, 4), rnd.uniform(-2, 2)])
            assert_close(alone.tensions(w), full.allocate(w).tensions.as_vector(), f"w = {w}")
        bad = np.array([math.nan, 0.0, 0.0])  # held: the previous tensions
        assert_close(alone.tensions(bad), full.allocate(bad).tensions.as_vector())
