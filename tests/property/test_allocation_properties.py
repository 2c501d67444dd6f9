"""Property tests: on random requests the exact solver and OSQP agree and respect the cones."""

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.control.allocation_osqp import OsqpAllocator
from gcs.core.control.geometry import ADAPTIVE_MAP, cone_violation_rad, wrench_matrix
from gcs.core.frames import unit
from gcs.core.types import AllocationStatus, Cone
from tests.conftest import allocation_settings

d = math.radians
CONES = (Cone(d(115), d(165)), Cone(d(25), d(75)))
CAP = 20.0
SETTINGS = allocation_settings(tension_max_N=CAP)
MATRICES = {
    "paper_D": wrench_matrix(np.array([0.5, 0.9]), np.array([-0.5, 0.9])),
    "notes_D": wrench_matrix(np.array([0.5, -0.75]), np.array([-0.5, -0.75])),
    "adaptive": ADAPTIVE_MAP,
}
ALLOCATORS = {k: (ExactAllocator(A, CONES, SETTINGS), OsqpAllocator(A, CONES, SETTINGS)) for k, A in MATRICES.items()}

fraction = st.floats(0.0, 1.0)
magnitude = st.floats(0.05, 5.0)


def violation_deg(T, ignore_below_N: float = 0.0):
    """The worst cable's angle outside its cone; a pull shorter than ``ignore_below_N`` has no direction
    worth judging (OSQP's absolute tolerance is 1e-7 N: a 6e-8 N answer may point anywhere)."""
    return max(
        [
            math.degrees(cone_violation_rad(T[2 * i : 2 * i + 2], CONES[i]))
            for i in range(2)
            if np.linalg.norm(T[2 * i : 2 * i + 2]) >= ignore_below_N
        ]
        or [0.0]
    )


@st.composite
def feasible_request(draw):
    """A request made from tensions strictly inside the cones, so A T = w has a feasible answer."""
    key = draw(st.sampled_from(sorted(MATRICES)))
    T = []
    for cone in CONES:
        a = cone.min_rad + (0.02 + 0.96 * draw(fraction)) * (cone.max_rad - cone.min_rad)
        T.extend(draw(magnitude) * unit(a))
    return key, MATRICES[key] @ np.array(T)


@settings(max_examples=300, deadline=None)
@given(feasible_request())
def test_exact_and_osqp_agree_on_feasible_requests(case):
    key, w = case
    exact, qp = ALLOCATORS[key]
    exact.reset()
    qp.reset()
    a, b = exact.allocate(w), qp.allocate(w)
    Ta, Tb = a.tensions.as_vector(), b.tensions.as_vector()
    assert a.status is AllocationStatus.OPTIMAL
    assert b.status is AllocationStatus.OPTIMAL
    assert np.max(np.abs(Ta - Tb)) <= 1e-3
    A = MATRICES[key]
    assert np.allclose(A @ Ta, w, atol=1e-9)
    assert np.allclose(A @ Tb, w, atol=1e-3)
    assert violation_deg(Ta) <= 1e-6 and violation_deg(Tb) <= 1e-3


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(MATRICES)), st.lists(st.floats(-50, 50), min_size=3, max_size=3))
@example("adaptive", [-5.960464477539063e-08, -1.0, 1.0])  # an answer of 6e-8 N: no direction to judge
def test_any_request_gives_a_finite_bounded_in_cone_answer(key, w):
    w = np.array(w)
    bound = CAP / math.cos(d(25)) + 1e-3  # cap along the axis, half width 25 deg
    for alloc in ALLOCATORS[key]:
        alloc.reset()
        res = alloc.allocate(w)
        T = res.tensions.as_vector()
        assert np.all(np.isfinite(T))
        assert violation_deg(T, ignore_below_N=1e-6) <= 1e-3
        assert np.linalg.norm(T[:2]) <= bound and np.linalg.norm(T[2:]) <= bound
        if res.status is AllocationStatus.OPTIMAL:
            assert res.residual_N <= SETTINGS.residual_tol
        else:
            # Flagged answers are the best the cones allow: never worse than pulling nothing.
            assert res.residual_N <= np.linalg.norm(w) + 1e-6


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(sorted(MATRICES)), st.lists(st.floats(-50, 50), min_size=3, max_size=3))
def test_exact_and_osqp_agree_on_relaxed_requests(key, w):
    exact, qp = ALLOCATORS[key]
    exact.reset()
    qp.reset()
    a, b = exact.allocate(np.array(w)), qp.allocate(np.array(w))
    if a.status is AllocationStatus.RELAXED and b.status is AllocationStatus.RELAXED:
        assert abs(a.residual_N - b.residual_N) <= 1e-3 * max(1.0, np.linalg.norm(w))


# The independent adaptive law's D moves with its contact estimates: one varying OSQP and one exact
# allocator take a new matrix on every call (contacts within +-0.1 m of NOTES' geometry).
VARYING = (
    ExactAllocator(MATRICES["notes_D"], CONES, SETTINGS),
    OsqpAllocator(MATRICES["notes_D"], CONES, SETTINGS, varying=True),
)
offset = st.floats(-0.1, 0.1)


@st.composite
def moving_contacts_request(draw):
    """Contacts near [+-0.5, -0.75] and a request made from tensions strictly inside the cones."""
    p1 = np.array([0.5 + draw(offset), -0.75 + draw(offset)])
    p2 = np.array([-0.5 + draw(offset), -0.75 + draw(offset)])
    T = []
    for cone in CONES:
        a = cone.min_rad + (0.02 + 0.96 * draw(fraction)) * (cone.max_rad - cone.min_rad)
        T.extend(draw(magnitude) * unit(a))
    A = wrench_matrix(p1, p2)
    return A, A @ np.array(T)


@settings(max_examples=300, deadline=None)
@given(st.lists(moving_contacts_request(), min_size=1, max_size=4))
def test_exact_and_osqp_agree_when_the_matrix_changes_every_call(cases):
    exact, qp = VARYING
    for A, w in cases:  # consecutive calls, warm-started, each with its own matrix
        exact.set_matrix(A)
        qp.set_matrix(A)
        a, b = exact.allocate(w), qp.allocate(w)
        Ta, Tb = a.tensions.as_vector(), b.tensions.as_vector()
        assert a.status is AllocationStatus.OPTIMAL and b.status is AllocationStatus.OPTIMAL
        assert np.allclose(A @ Ta, w, atol=1e-9) and np.allclose(A @ Tb, w, atol=1e-3)
        assert np.max(np.abs(Ta - Tb)) <= 1e-3
        assert violation_deg(Ta) <= 1e-6 and violation_deg(Tb) <= 1e-3


@settings(max_examples=100, deadline=None)
@given(moving_contacts_request(), st.lists(st.floats(-50, 50), min_size=3, max_size=3))
def test_a_new_matrix_gives_what_a_fresh_allocator_for_it_gives(case, w):
    A, _ = case
    exact, qp = VARYING
    exact.set_matrix(A)
    qp.set_matrix(A)
    for moved, fresh in ((exact, ExactAllocator(A, CONES, SETTINGS)), (qp, OsqpAllocator(A, CONES, SETTINGS))):
        moved.reset()
        a, b = moved.allocate(np.array(w)), fresh.allocate(np.array(w))
        assert a.status is b.status
        assert np.max(np.abs(a.tensions.as_vector() - b.tensions.as_vector())) <= 1e-3 * max(1.0, max(map(abs, w)))
