"""The loop timing design (gcs.core.control.lead): lead, vehicle gains, and what they buy on the full plant."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.config import load_config
from gcs.core.control.lead import OMEGA_MAX_RADPS, LoopTiming, box_ahead
from gcs.core.trajectory import Circle
from gcs.core.types import BoxState, Reference
from sim_backend.experiments import run_full_experiment
from tests.conftest import ROOT


def test_the_lead_is_the_dead_time_plus_the_attitude_lag():
    timing = LoopTiming(delay_s=0.025, period_s=0.01, attitude_p_per_s=6.5)
    assert timing.dead_time_s == pytest.approx(0.055)
    assert timing.lead_s() == pytest.approx(0.055 + 1 / 6.5)


@given(
    st.floats(0.0, 0.1), st.floats(0.0, 0.1), st.floats(1 / 1000, 1 / 20), st.floats(2.0, 12.0), st.floats(2.0, 12.0)
)
def test_the_vehicle_loop_slows_with_delay_and_never_exceeds_the_cap(d1, d2, period, p1, p2):
    lo, hi = sorted((d1, d2))
    slow_p, fast_p = sorted((p1, p2))
    w = lambda d, p: LoopTiming(d, period, p).vehicle_loop_omega_radps()  # noqa: E731
    assert 0.0 < w(hi, slow_p) <= w(lo, slow_p) <= OMEGA_MAX_RADPS
    assert w(hi, slow_p) <= w(hi, fast_p)


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-1, 1), st.floats(-2, 2), st.floats(0.0, 0.5))
def test_the_box_moved_ahead_keeps_its_errors(y, z, theta, vy, lead_s):
    circle = Circle(0.0, 2.5, 1.0, 1.3, 0.2, 0.1, 0.2, 0.7)
    now, ahead = circle.at(3.0), circle.at(3.0 + lead_s)
    box = BoxState.from_floats(3.0, y, z, theta, vy, -vy, 0.3)
    moved = box_ahead(box, now, ahead)
    assert moved.t_s == ahead.t_s
    for got, want in (
        (moved.p_W_m - ahead.p_W_m, box.p_W_m - now.p_W_m),
        (moved.v_W_mps - ahead.v_W_mps, box.v_W_mps - now.v_W_mps),
        ([moved.theta_rad - ahead.theta_rad], [box.theta_rad - now.theta_rad]),
        ([moved.omega_radps - ahead.omega_radps], [box.omega_radps - now.omega_radps]),
    ):
        assert list(got) == pytest.approx(list(want), abs=1e-12)


def _px4_default_25ms(**gcs):
    cfg = load_config(ROOT / "configs/full_exp3.toml")
    return cfg.model_copy(
        update={
            "runs": cfg.runs[:1],
            "vehicle": cfg.vehicle.model_copy(update={"mc_roll_p": 6.5}),
            "gcs": cfg.gcs.model_copy(update={"delay_s": 0.025, **gcs}),
        }
    )


def test_px4s_default_attitude_gain_with_25_ms_each_way_holds_the_box():
    """MC_ROLL_P 6.5, 25 ms each way, 100 Hz, unknown box: the designed gains and lead carry it within
    a centimetre; NOTES' fixed retune (kp 36, kv 12, no lead) on the same loop misses by centimetres or drops it."""
    ((_, designed),) = run_full_experiment(_px4_default_25ms())
    assert designed["slip_events"] == 0 and not designed["released"]
    assert designed["rms_pos_m"] < 0.01
    ((_, fixed),) = run_full_experiment(_px4_default_25ms(kp_per_s2=36.0, kv_per_s=12.0, lead_s=0.0))
    assert fixed["released"] or not math.isfinite(fixed["rms_pos_m"]) or fixed["rms_pos_m"] > 0.03


@given(st.lists(st.floats(-1e3, 1e3), min_size=9, max_size=9))
def test_a_reference_gives_back_the_floats_it_was_built_from(values):
    """The concurrency step reads the reference as the nine floats the layer's nominal path takes."""
    assert Reference.from_floats(1.5, *values).as_floats() == tuple(values)
