"""Allocators: statuses, best-effort answers, and the OSQP set-up-once contract."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.core.control.allocation import PseudoInverseAllocator
from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.control.allocation_osqp import OsqpAllocator, OsqpProblem
from gcs.core.control.geometry import cone_violation_rad
from gcs.core.types import AllocationStatus
from tests.conftest import allocation_settings

HOVER = np.array([0.0, 0.98, 0.0])


def in_cones(T, cones, tol_deg=1e-4):
    return all(math.degrees(cone_violation_rad(T[2 * i : 2 * i + 2], cones[i])) <= tol_deg for i in range(2))


def test_pinv_reproduces_the_wrench_but_leaves_the_cones(paper_D, paper_cones):
    res = PseudoInverseAllocator(paper_D).allocate(HOVER)
    T = res.tensions.as_vector()
    assert np.allclose(paper_D @ T, HOVER)
    assert res.status is AllocationStatus.OPTIMAL
    # Vertical cables at hover: 25 deg outside cable 1's cone, 15 deg outside cable 2's.
    assert math.degrees(cone_violation_rad(T[:2], paper_cones[0])) == pytest.approx(25.0)


@pytest.mark.parametrize("cls", [ExactAllocator, OsqpAllocator])
def test_hover_is_optimal_inside_the_cones(cls, paper_D, paper_cones):
    res = cls(paper_D, paper_cones, allocation_settings()).allocate(HOVER)
    T = res.tensions.as_vector()
    assert res.status is AllocationStatus.OPTIMAL
    assert np.allclose(paper_D @ T, HOVER, atol=1e-3)
    assert in_cones(T, paper_cones)
    assert "cable1_min" in res.active  # the minimum-norm squeeze just reaches cable 1's edge
    assert res.solve_time_s > 0


@pytest.mark.parametrize("cls", [ExactAllocator, OsqpAllocator])
def test_downward_force_is_relaxed_not_pushed(cls, paper_D, paper_cones):
    """Cables cannot push the box down: the answer is flagged and stays in the cones."""
    res = cls(paper_D, paper_cones, allocation_settings()).allocate(np.array([0.0, -1.0, 0.0]))
    assert res.status is AllocationStatus.RELAXED
    assert res.residual_N == pytest.approx(1.0, abs=1e-3)
    assert in_cones(res.tensions.as_vector(), paper_cones)


@pytest.mark.parametrize("cls", [ExactAllocator, OsqpAllocator, PseudoInverseAllocator])
@pytest.mark.parametrize("bad", [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]])
def test_non_finite_request_gives_previous_tensions_flagged(cls, bad, paper_D, paper_cones):
    alloc = cls(paper_D) if cls is PseudoInverseAllocator else cls(paper_D, paper_cones, allocation_settings())
    good = alloc.allocate(HOVER).tensions.as_vector()
    res = alloc.allocate(np.array(bad))
    assert res.status is AllocationStatus.INFEASIBLE_BEST_EFFORT
    assert np.allclose(res.tensions.as_vector(), good)
    assert np.all(np.isfinite(res.tensions.as_vector()))


def test_osqp_failure_falls_back_to_exact_answer_flagged(paper_D, paper_cones):
    alloc = OsqpAllocator(paper_D, paper_cones, allocation_settings(max_iter=1))
    res = alloc.allocate(np.array([0.2, 1.3, 0.1]))
    assert res.status is AllocationStatus.INFEASIBLE_BEST_EFFORT
    exact = ExactAllocator(paper_D, paper_cones, allocation_settings()).allocate(np.array([0.2, 1.3, 0.1]))
    assert np.allclose(res.tensions.as_vector(), exact.tensions.as_vector())


def test_osqp_is_set_up_once_and_updated(paper_D, paper_cones, monkeypatch):
    alloc = OsqpAllocator(paper_D, paper_cones, allocation_settings())
    solver = alloc._qp.solver
    monkeypatch.setattr(solver, "setup", lambda *a, **k: pytest.fail("setup called per tick"))
    a = alloc.allocate(HOVER).tensions.as_vector()
    b = alloc.allocate(1.5 * HOVER).tensions.as_vector()
    assert alloc._qp.solver is solver
    assert np.allclose(b, 1.5 * a, atol=1e-3)


def test_osqp_public_api_gives_the_fast_paths_answers(paper_D, paper_cones):
    """osqp's private extension object (the fast path) against its public API on the same requests,
    warm and cold: the same tensions (within 1e-9: both run the same C calls) and statuses."""
    settings = allocation_settings(tension_max_N=5.0)
    fast, public = (OsqpAllocator(paper_D, paper_cones, settings, fast=f) for f in (True, False))
    assert fast._qp.fast and not public._qp.fast
    rng = np.random.default_rng(3)
    requests = [HOVER, np.array([0.0, -1.0, 0.0]), np.array([0.0, 20.0, 0.0]), *rng.uniform(-3, 3, (50, 3))]
    statuses = set()
    for k, w in enumerate(requests):
        a, b = fast.allocate(w, warm=k % 7 != 0), public.allocate(w, warm=k % 7 != 0)
        assert a.status is b.status
        np.testing.assert_allclose(b.tensions.as_vector(), a.tensions.as_vector(), rtol=1e-9, atol=1e-12)
        statuses.add(a.status)
    assert statuses == {AllocationStatus.OPTIMAL, AllocationStatus.RELAXED}


def test_osqp_private_path_is_used_only_when_it_is_there(paper_D, paper_cones):
    """Another osqp whose wrapper lacks the private object, or has one of another shape, gets the public API."""
    solver = OsqpAllocator(paper_D, paper_cones, allocation_settings())._qp.solver
    assert OsqpProblem.private_extension(solver) is solver._solver
    assert OsqpProblem.private_extension(SimpleNamespace(n=5)) is None
    assert OsqpProblem.private_extension(SimpleNamespace(n=5, _solver=object())) is None
    no_info = SimpleNamespace(update_data_vec=len, warm_start=len, solve=len, solution=SimpleNamespace(x=[0.0] * 5))
    assert OsqpProblem.private_extension(SimpleNamespace(n=5, _solver=no_info)) is None


def test_tension_cap_is_respected(paper_D, paper_cones):
    cap = 2.0
    for cls in (ExactAllocator, OsqpAllocator):
        res = cls(paper_D, paper_cones, allocation_settings(tension_max_N=cap)).allocate(np.array([0.0, 20.0, 0.0]))
        T = res.tensions.as_vector()
        assert res.status is AllocationStatus.RELAXED
        for i, cone in enumerate(paper_cones):
            axis = np.array([math.cos((cone.min_rad + cone.max_rad) / 2), math.sin((cone.min_rad + cone.max_rad) / 2)])
            assert axis @ T[2 * i : 2 * i + 2] <= cap + 1e-4


def test_smoothing_pulls_towards_the_previous_answer(paper_D, paper_cones):
    """With mu > 0 the free squeeze follows T_prev instead of jumping to the minimum norm."""
    w = np.array([0.0, 0.98, 0.0])
    plain = ExactAllocator(paper_D, paper_cones, allocation_settings())
    smooth = ExactAllocator(paper_D, paper_cones, allocation_settings(mu=5.0))
    big_squeeze = np.array([-0.9, 0.49, 0.9, 0.49])  # inside both cones, same wrench as hover
    smooth.set_previous(big_squeeze)
    Ts = smooth.allocate(w).tensions.as_vector()
    Tp = plain.allocate(w).tensions.as_vector()
    assert np.linalg.norm(Ts) > np.linalg.norm(Tp) + 0.1
    assert np.allclose(paper_D @ Ts, w)
    osqp_smooth = OsqpAllocator(paper_D, paper_cones, allocation_settings(mu=5.0))
    osqp_smooth.set_previous(big_squeeze)
    assert np.allclose(osqp_smooth.allocate(w).tensions.as_vector(), Ts, atol=1e-3)
