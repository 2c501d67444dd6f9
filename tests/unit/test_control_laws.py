"""Wrench PD (eqs. 6-8) and the Slotine-Li adaptive law."""

import math

import numpy as np
import pytest

from gcs.core.control.adaptive import EstimateBounds, SlotineLiAdaptive, estimates_from_model
from gcs.core.control.wrench import WrenchPD
from gcs.core.trajectory import SetPoint
from gcs.core.types import BoxState, Estimates
from tests.conftest import adaptive_gains, circle, estimate_bounds, paper_pd_gains


def sym(mass_kg, beta1_kgm, beta2, p_y_m=1.0) -> Estimates:
    """Physical estimates of the symmetric law's (m, beta1, beta2) with contacts at +-p_y."""
    return Estimates(mass_kg, beta1_kgm * p_y_m, (p_y_m, beta2 * p_y_m), (-p_y_m, beta2 * p_y_m))


def at_rest(y=0.0, z=0.0, theta=0.0, t=0.0):
    return BoxState(t, [y, z], theta, [0.0, 0.0], 0.0)


def test_pd_hover_wrench_is_weight_in_body_frame():
    law = WrenchPD(0.1, 0.1, paper_pd_gains(), True, 9.8)
    theta = 0.3
    w = law.wrench(at_rest(theta=theta), SetPoint(0.0, 0.0, theta).at(0.0))
    # R^T [0, m g]: the weight expressed in the tilted box frame.
    assert np.allclose(w.force_B_N, [math.sin(theta) * 0.98, math.cos(theta) * 0.98])
    assert w.torque_Nm == pytest.approx(0.0)


def test_feedforward_adds_m_times_reference_acceleration():
    ref = circle().at(0.0)  # the paper's circle (gcs.config's default): acceleration [-1, 0]
    state = BoxState(0.0, ref.p_W_m, 0.0, ref.v_W_mps, 0.0)
    with_ff = WrenchPD(0.1, 0.1, paper_pd_gains(), feedforward=True, gravity_mps2=9.8).wrench(state, ref)
    as_written = WrenchPD(0.1, 0.1, paper_pd_gains(), feedforward=False, gravity_mps2=9.8).wrench(state, ref)
    assert np.allclose(with_ff.force_B_N - as_written.force_B_N, [-0.1, 0.0])


def test_pd_pushes_towards_the_reference():
    law = WrenchPD(0.1, 0.1, paper_pd_gains(), True, 9.8)
    w = law.wrench(at_rest(y=-1.0, theta=0.0), SetPoint(0.0, 0.0, 0.2).at(0.0))
    assert w.force_B_N[0] > 0 and w.torque_Nm > 0


def test_estimates_from_model():
    e = estimates_from_model(0.1, 0.1, (0.5, 0.9), (-0.5, 0.8))
    assert (e.mass_kg, e.inertia_kgm2, e.p1_B_m, e.p2_B_m) == (0.1, 0.1, (0.5, 0.9), (-0.5, 0.8))
    assert (e.beta1_kgm, e.beta2) == pytest.approx((0.2, 1.8))
    with pytest.raises(ValueError):
        estimates_from_model(0.1, 0.1, (-0.5, 0.9), (0.5, 0.9))


def test_the_symmetric_law_reports_physical_estimates_from_its_betas():
    law = SlotineLiAdaptive(sym(0.05, 0.2, 1.5, p_y_m=0.5), adaptive_gains(), estimate_bounds(), 9.8, adapt=False)
    e = law.estimates
    assert e.inertia_kgm2 == pytest.approx(0.1) and e.p1_B_m == pytest.approx((0.5, 0.75))
    assert e.p2_B_m == pytest.approx((-0.5, 0.75)) and law.parameters == pytest.approx((0.05, 0.2, 1.5))


def test_mass_estimate_rises_when_the_box_sags():
    law = SlotineLiAdaptive(sym(0.05, 0.1, 1.5), adaptive_gains(), estimate_bounds(), 9.8, adapt=True)
    ref = SetPoint(0.0, 1.0, 0.0).at(0.0)
    for _ in range(10):
        law.request(at_rest(z=0.9), ref, 0.01)
    assert law.estimates.mass_kg > 0.05


def test_frozen_adaptation_keeps_the_estimates():
    law = SlotineLiAdaptive(sym(0.05, 0.1, 1.5), adaptive_gains(), estimate_bounds(), 9.81, adapt=False)
    ref = SetPoint(0.0, 1.0, 0.2).at(0.0)
    for _ in range(10):
        law.request(at_rest(z=0.5), ref, 0.01)
    assert (law.estimates.mass_kg, law.estimates.beta1_kgm, law.estimates.beta2) == (0.05, 0.1, 1.5)


def test_projection_holds_the_bounds():
    bounds = EstimateBounds((0.02, 2.0), (0.01, 5.0), (0.0, 5.0))
    law = SlotineLiAdaptive(sym(0.05, 0.1, 0.1), adaptive_gains(), bounds, 9.81, adapt=True)
    ref = SetPoint(0.0, 0.0, 0.0).at(0.0)
    for _ in range(2000):  # box far above the reference: the mass estimate is driven down hard
        v, est = law.request(at_rest(z=5.0, theta=0.5), ref, 0.01)
        assert bounds.mass_kg[0] <= est.mass_kg <= bounds.mass_kg[1]
        assert bounds.beta1_kgm[0] <= est.beta1_kgm <= bounds.beta1_kgm[1]
        assert bounds.beta2[0] <= est.beta2 <= bounds.beta2[1]
        assert np.all(np.isfinite(v))
    assert law.estimates.mass_kg == pytest.approx(0.02)


def test_initial_estimates_outside_bounds_are_clamped():
    law = SlotineLiAdaptive(sym(10.0, 0.1, -1.0), adaptive_gains(), estimate_bounds(), 9.81, adapt=True)
    assert law.estimates.mass_kg == 2.0 and law.estimates.beta2 == 0.0
