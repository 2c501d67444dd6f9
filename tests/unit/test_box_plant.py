"""The box-level plant: exact solutions RK4 must reproduce, invariants, events and the ZOH loop."""

import math

import numpy as np
import pytest

from gcs.core.control.allocation import PseudoInverseAllocator
from gcs.core.control.box_controller import BoxController
from gcs.core.control.geometry import wrench_matrix
from gcs.core.control.wrench import WrenchPD
from gcs.core.trajectory import SetPoint
from sim_backend.box_plant import BoxTruth, derivative, rk4_step
from sim_backend.box_sim import LOG_COLUMNS, SimSettings, run_box
from sim_backend.events import MassStep
from tests.conftest import paper_pd_gains

BOX = BoxTruth(0.1, 0.1, (0.5, 0.9), (-0.5, 0.9), 9.8)


def integrate(x, T, box, dt, n):
    for _ in range(n):
        x = rk4_step(x, T, box, dt)
    return x


def test_free_fall_with_spin_is_exact_and_conserves_energy():
    x0 = (0.0, 10.0, 0.0, 1.0, 2.0, 3.0)
    x = integrate(x0, (0.0,) * 4, BOX, 1e-3, 1000)
    assert x[1] == pytest.approx(10.0 + 2.0 - 0.5 * 9.8, abs=1e-9)
    assert x[0] == pytest.approx(1.0) and x[2] == pytest.approx(3.0)

    def energy(s):
        return (
            0.5 * BOX.mass_kg * (s[3] ** 2 + s[4] ** 2) + 0.5 * BOX.inertia_kgm2 * s[5] ** 2 + BOX.mass_kg * 9.8 * s[1]
        )

    assert energy(x) == pytest.approx(energy(x0), rel=1e-9)


def test_hover_tensions_hold_the_box_still():
    T = (-0.2285, 0.49, 0.2285, 0.49)  # weight 0.98 N shared, zero net torque
    x = integrate((0.0, 1.0, 0.0, 0.0, 0.0, 0.0), T, BOX, 1e-3, 2000)
    assert np.allclose(x, (0.0, 1.0, 0.0, 0.0, 0.0, 0.0), atol=1e-9)


def test_a_couple_turns_the_box_without_moving_its_centre():
    box = BoxTruth(0.1, 0.1, (0.5, 0.0), (-0.5, 0.0), 0.0)  # no gravity, contacts on the y axis
    T = (0.0, 0.1, 0.0, -0.1)  # equal and opposite: torque 0.1 N m, no net force at theta = 0
    dx = derivative((0.0,) * 6, T, box)
    assert dx[3:5] == (0.0, 0.0) and dx[5] == pytest.approx(1.0)
    x = integrate((0.0,) * 6, T, box, 1e-3, 500)
    assert x[2] == pytest.approx(0.5 * 1.0 * 0.5**2, rel=1e-6)


def test_force_is_applied_in_the_box_frame():
    box = BoxTruth(1.0, 1.0, (0.0, 0.0), (0.0, 0.0), 0.0)
    dx = derivative((0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), box)
    assert dx[3] == pytest.approx(0.0, abs=1e-12) and dx[4] == pytest.approx(1.0)  # body +y is world +z


def test_loop_logs_each_control_tick_and_applies_events():
    ctrl = BoxController(
        WrenchPD(0.1, 0.1, paper_pd_gains(), True, 9.8), PseudoInverseAllocator(wrench_matrix((0.5, 0.9), (-0.5, 0.9)))
    )
    log = run_box(
        "t",
        BOX,
        _cones(),
        ctrl,
        SetPoint(0.0, 0.0, 0.0),
        (0.0,) * 6,
        SimSettings(2.0, 1000.0, 100.0),
        (MassStep(1.0, 0.2),),
    )
    c = log.columns
    assert len(c["t_s"]) == 201 and set(c) == set(LOG_COLUMNS)
    assert np.allclose(np.diff(c["t_s"]), 0.01)
    assert c["mass_true_kg"][99] == 0.1 and c["mass_true_kg"][100] == 0.2
    assert (1.0, "mass -> 0.2 kg") in log.events
    assert c["pos_err_m"][-1] > 0.05  # the controller's model is now wrong: the box sags


def test_control_rate_must_divide_physics_rate():
    with pytest.raises(ValueError):
        SimSettings(1.0, 1000.0, 300.0).control_every()


def _cones():
    from gcs.core.types import Cone

    return Cone(math.radians(115), math.radians(165)), Cone(math.radians(25), math.radians(75))
