"""The adaptive law with both contacts estimated independently (gcs.core.control.adaptive_contacts)."""

import math

import numpy as np
import pytest

from gcs import build
from gcs.config import ConfigError, ExperimentConfig, load_config
from gcs.core.control.adaptive_contacts import ContactBounds, IndependentContactsAdaptive
from gcs.core.control.allocation_osqp import OsqpAllocator
from gcs.core.control.geometry import wrench_matrix
from gcs.core.trajectory import SetPoint
from gcs.core.types import BoxState, Estimates, Tensions
from sim_backend.experiments import run_experiment
from tests.conftest import ROOT, allocation_settings

# Contacts offset differently at the two edges (issue 15): the GCS believes [+-0.5, -0.75].
P1_TRUE, P2_TRUE = (0.55, -0.70), (-0.45, -0.80)
EXP3 = (ROOT / "configs/full_exp3.toml").read_text()
# The shipped law's lines in full_exp3.toml, which these tests replace.
SHIPPED_LAW = EXP3[EXP3.index('contacts = "independent"') : EXP3.index("\n", EXP3.index("gamma_contacts = 0.0"))]


def box_case(contacts: str, mass_kg: float = 0.3) -> ExperimentConfig:
    """full_exp3's box and gains on the box plant at 100 Hz, true contacts asymmetric, only the adaptive run."""
    d = load_config(ROOT / "configs/full_exp3.toml").model_dump()
    d["box"].update(mass_kg=mass_kg, p1_B_m=P1_TRUE, p2_B_m=P2_TRUE)
    d["sim"].update(control_rate_hz=100.0, duration_s=20.0)
    d["adaptive"]["contacts"] = contacts
    # On the box plant the tensions act as allocated: the law's own contact update (full_exp3 leaves
    # its contacts to the cables' geometry, which the box plant has not).
    d["adaptive"]["gamma_contacts"] = 1.0
    d["runs"] = [r for r in d["runs"] if r["name"] == "adaptive"]
    return ExperimentConfig.model_validate(d)


def window_rms(log, key, t0=10.0):
    t, v = log.columns["t_s"], np.asarray(log.columns[key], dtype=float)
    return float(np.sqrt(np.mean(v[t >= t0] ** 2)))


def test_asymmetric_contacts_leave_no_tilt_with_the_independent_law():
    ((sym_log, sym),) = run_experiment(box_case("symmetric"))
    ((ind_log, ind),) = run_experiment(box_case("independent"))
    # The symmetric law cannot represent the asymmetry: a steady tilt of degrees (issue 15: 2.7 deg).
    assert sym["rms_theta_deg"] > 1.0
    assert abs(np.mean(sym_log.columns["theta_err_deg"][sym_log.columns["t_s"] >= 10.0])) > 1.0
    # Both contacts adapted: the tracking error and the tilt vanish.
    assert ind["rms_theta_deg"] < 0.05 and ind["rms_pos_m"] < 1e-3 and ind["slip_events"] == 0
    assert window_rms(ind_log, "theta_err_deg") < 0.05
    c = ind_log.columns
    assert c["mass_hat_kg"][-1] == pytest.approx(0.3, rel=0.02)
    # The excited combination is learned: the torque the estimates predict for the hover tensions.
    p1, p2 = (c["p1y_hat_m"][-1], c["p1z_hat_m"][-1]), (c["p2y_hat_m"][-1], c["p2z_hat_m"][-1])
    assert abs(p1[0] - P1_TRUE[0]) < abs(0.5 - P1_TRUE[0]) and abs(p2[0] - P2_TRUE[0]) < abs(-0.5 - P2_TRUE[0])


def law(adapt=True, half_width_m=0.1) -> IndependentContactsAdaptive:
    cfg = box_case("independent")
    initial = Estimates(0.05, 0.05, (0.5, -0.75), (-0.5, -0.75))
    bounds = ContactBounds.around(initial, (0.02, 2.0), (0.005, 5.0), half_width_m)
    return IndependentContactsAdaptive(initial, build.contact_gains_of(cfg.adaptive), bounds, 9.8, adapt)


def test_projection_holds_every_bound_and_keeps_the_contacts_apart():
    lw = law()
    b = lw.bounds
    ref = SetPoint(0.0, 0.0, 0.0).at(0.0)
    rng = np.random.default_rng(7)
    for _ in range(3000):  # far off the reference, tilted, spinning: estimates driven hard
        state = BoxState(0.0, rng.uniform(-5, 5, 2), rng.uniform(-1, 1), rng.uniform(-5, 5, 2), rng.uniform(-5, 5))
        w, _ = lw.request(state, ref, 0.01)
        lw.learn(Tensions.from_vector(rng.uniform(-20, 20, 4)))
        e = lw.estimates
        assert b.mass_kg[0] <= e.mass_kg <= b.mass_kg[1] and b.inertia_kgm2[0] <= e.inertia_kgm2 <= b.inertia_kgm2[1]
        for p, box in ((e.p1_B_m, b.p1_B_m), (e.p2_B_m, b.p2_B_m)):
            assert box[0][0] <= p[0] <= box[0][1] and box[1][0] <= p[1] <= box[1][1]
        assert e.p1_B_m[0] > e.p2_B_m[0] and np.linalg.matrix_rank(lw.matrix) == 3
        assert np.all(np.isfinite(w))
    at_a_bound = [e.mass_kg in b.mass_kg, e.p1_B_m[0] in b.p1_B_m[0], e.p2_B_m[1] in b.p2_B_m[1]]
    assert any(at_a_bound)  # the bounds were reached, not merely respected by chance


def test_frozen_adaptation_keeps_the_estimates_and_the_matrix():
    lw = law(adapt=False)
    before, D = lw.estimates, lw.matrix.copy()
    for _ in range(10):
        lw.request(BoxState(0.0, [0.0, -1.0], 0.3, [0.0, 0.0], 0.5), SetPoint(0.0, 0.0, 0.0).at(0.0), 0.01)
        lw.learn(Tensions.from_vector([-1.0, 2.0, 1.0, 2.0]))
    assert lw.estimates.values() == before.values() and np.array_equal(lw.matrix, D)
    assert np.array_equal(D, wrench_matrix((0.5, -0.75), (-0.5, -0.75)))


def test_contact_boxes_that_overlap_in_y_are_refused():
    model = Estimates(0.1, 0.1, (0.2, -0.75), (-0.2, -0.75))
    with pytest.raises(ValueError, match="p1_y > p2_y"):
        ContactBounds.around(model, (0.02, 2.0), (0.005, 5.0), 0.25)


def test_a_fixed_matrix_osqp_allocator_refuses_a_new_matrix():
    D = wrench_matrix((0.5, -0.75), (-0.5, -0.75))
    qp = OsqpAllocator(D, build.cones_of(box_case("symmetric")), allocation_settings())
    qp.set_matrix(D.copy())  # the same matrix: nothing to do
    with pytest.raises(ValueError, match="varying"):
        qp.set_matrix(wrench_matrix((0.55, -0.7), (-0.45, -0.8)))


def test_the_layer_places_the_cables_at_the_laws_contact_estimates():
    cfg = box_case("independent")
    cfg = cfg.model_copy(update={"runs": [r.model_copy(update={"adapt": True}) for r in cfg.runs]})
    controller = build.build_controller(cfg, cfg.runs[0])
    layer = build.build_layer(cfg, cfg.runs[0], controller)
    box = BoxState(0.0, [1.0, -0.05], -0.05, [0.0, 0.0], 0.0)  # tilted and low: the contacts move
    for _ in range(50):
        controller.tick(box, build.trajectory_of(cfg).at(0.0), 0.01)
        layer.update_contacts(box, [], 0.01)
    est = controller.law.estimates
    assert est.p1_B_m != (0.5, -0.75)
    assert layer.contacts_B_m == [est.p1_B_m, est.p2_B_m]
    layer.nominal_positions(build.trajectory_of(cfg), 0.0)  # the nominal path allocates through D(phat)
    assert np.array_equal(layer.nominal_allocator.A, controller.law.matrix)


@pytest.mark.parametrize(
    "old, new, names",
    [
        (SHIPPED_LAW, 'contacts = "both"', "adaptive.contacts"),
        ("lam_radps = 2.0", "lam_radps = 2.0\ngamma_inertia = -1.0", "adaptive.gamma_inertia"),
        ("lam_radps = 2.0", "lam_radps = 2.0\ngamma_contact = 1.0", "adaptive.gamma_contact"),
        ("lam_radps = 2.0", "lam_radps = 2.0\ninertia_bounds_kgm2 = [1.0, 0.5]", "adaptive.inertia_bounds_kgm2"),
        (SHIPPED_LAW, 'contacts = "independent"\ncontact_bounds_m = 0.6', "adaptive.contact_bounds_m"),
        (SHIPPED_LAW, 'contacts = "independent"\ncontact_bounds_m = 0.5', "adaptive.contact_bounds_m"),
        ("contact_gain_per_s = 0.5", 'contact_gain_per_s = 0.5\nlayer_contacts = "both"', "gcs.layer_contacts"),
    ],
)
def test_bad_adaptive_keys_name_the_key(tmp_path, old, new, names):
    assert old in EXP3
    p = tmp_path / "c.toml"
    p.write_text(EXP3.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert names in str(err.value) and "\n" not in str(err.value)


def test_the_independent_law_is_chosen_by_config_and_its_keys_reach_it(tmp_path):
    p = tmp_path / "c.toml"
    text = EXP3.replace(
        SHIPPED_LAW,
        'contacts = "independent"\ngamma_inertia = 0.3\ngamma_contacts = 0.7\ncontact_bounds_m = 0.08\n'
        "inertia_bounds_kgm2 = [0.01, 1.0]",
    )
    p.write_text(text)
    cfg = load_config(p)
    law = build.build_controller(cfg, cfg.runs[0]).law
    assert isinstance(law, IndependentContactsAdaptive)
    assert (law.gains.gamma_inertia, law.gains.gamma_contacts) == (0.3, 0.7)
    assert law.bounds.inertia_kgm2 == (0.01, 1.0)
    assert np.allclose(law.bounds.p1_B_m, ((0.42, 0.58), (-0.83, -0.67)))
    assert math.isclose(load_config(ROOT / "configs/paper_exp3.toml").adaptive.gamma[2], 200.0)


def full_case(contacts: str, **changes) -> ExperimentConfig:
    """full_exp3 on the full plant with the asymmetric box of 0.3 kg, only the adaptive run."""
    d = load_config(ROOT / "configs/full_exp3.toml").model_dump()
    d["box"].update(mass_kg=0.3, p1_B_m=P1_TRUE, p2_B_m=P2_TRUE)
    d["adaptive"].update(contacts=contacts, **changes.get("adaptive", {}))
    d["gcs"].update(changes.get("gcs", {}))
    d["runs"] = [r for r in d["runs"] if r["name"] == "adaptive"]
    return ExperimentConfig.model_validate(d)


def test_on_the_full_plant_the_contacts_move_towards_the_truth_and_the_steady_tilt_shrinks():
    from sim_backend.experiments import run_full_experiment

    ((sym_log, sym),) = run_full_experiment(full_case("symmetric"))
    # The layer places the cables at the law's estimates and hands its along-cable correction back.
    cfg = full_case("independent", adaptive={"gamma_contacts": 0.1}, gcs={"contact_gain_per_s": 2.0})
    ((log, m),) = run_full_experiment(cfg)
    assert m["slip_events"] == 0 and sym["slip_events"] == 0
    c, t = log.columns, log.columns["t_s"]

    def mean_tilt_deg(lg):
        return abs(float(np.mean(lg.columns["theta_err_deg"][lg.columns["t_s"] >= 10.0])))

    assert mean_tilt_deg(sym_log) > 1.0  # the symmetric law's steady tilt (issue 15: 1.2 deg)
    assert mean_tilt_deg(log) < 0.5
    for key, true, start in (("p1y_hat_m", 0.55, 0.5), ("p1z_hat_m", -0.70, -0.75), ("p2y_hat_m", -0.45, -0.5)):
        assert abs(c[key][-1] - true) < 0.5 * abs(start - true), key  # more than halfway there in 20 s
    # The layer follows the law: a row logs the estimates the tick used and the layer's after it.
    assert np.array_equal(c["contact1_y_B_m"][:-1], c["p1y_hat_m"][1:]) and t[-1] > 19.0


def test_the_shipped_estimator_finds_both_contacts_from_the_cables_geometry():
    """full_exp3 as shipped (the law's own contact update off, the layer's estimators on): the contacts
    reach the truth across the cables too, which each cable's length alone cannot see."""
    from sim_backend.experiments import run_full_experiment

    shipped = full_case("independent")
    radial_only = full_case("independent", gcs={"contact_concurrency_gain_per_s": 0.0})
    errors = []
    for cfg in (shipped, radial_only):
        ((log, m),) = run_full_experiment(cfg)
        assert m["slip_events"] == 0
        c = log.columns
        est = np.array([c["p1y_hat_m"][-1], c["p1z_hat_m"][-1], c["p2y_hat_m"][-1], c["p2z_hat_m"][-1]])
        errors.append(float(np.linalg.norm(est - np.array([*P1_TRUE, *P2_TRUE]))))
    start = float(np.linalg.norm(np.array([0.5, -0.75, -0.5, -0.75]) - np.array([*P1_TRUE, *P2_TRUE])))
    assert errors[0] < 0.35 * start and errors[0] < 0.5 * errors[1], errors


def test_the_torque_residual_vanishes_at_the_true_contacts_only():
    """Cables from the true contacts along the directions of an exact allocation on them carry the box
    with no torque left over; contacts moved across a cable leave one."""
    from gcs.core.control.geometry import wrench_matrix
    from gcs.core.types import VehicleState

    cfg = full_case("independent")
    controller = build.build_controller(cfg, cfg.runs[0])
    layer = build.build_layer(cfg, cfg.runs[0], controller)
    ref = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # hover at the origin
    law_ = controller.law
    law_.set_contacts([P1_TRUE, P2_TRUE])
    allocator = layer.nominal_allocator
    allocator.set_matrix(wrench_matrix(P1_TRUE, P2_TRUE))
    allocator.reset()
    T = allocator.tensions(layer.nominal_request(ref))
    vehicles = []
    for j in range(4):
        i = j % 2
        (py, pz), (ty, tz) = (P1_TRUE, P2_TRUE)[i], (T[2 * i], T[2 * i + 1])
        n = math.hypot(ty, tz)
        vehicles.append(VehicleState.from_floats(0.0, py + 0.75 * ty / n, pz + 0.75 * tz / n, 0.0, 0.0, 0.0, 0.0))
    V = [(v.p_W_m[0], v.p_W_m[1]) for v in vehicles[:2]]
    box = BoxState.from_floats(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    request = tuple(layer.nominal_request(ref))  # at theta_d = 0, {B} is {W}
    assert abs(layer._torque_residual_Nm([*P1_TRUE, *P2_TRUE], box, V, request)) < 1e-9
    (py, pz), (ty, tz) = P1_TRUE, (T[0], T[1])
    n = math.hypot(ty, tz)
    across = [py - 0.02 * tz / n, pz + 0.02 * ty / n, *P2_TRUE]  # contact 1 moved 2 cm across its cable
    assert abs(layer._torque_residual_Nm(across, box, V, request)) > 1e-3
