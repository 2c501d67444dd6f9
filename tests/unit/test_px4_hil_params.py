"""What `--vehicles px4` sets on PX4 so that it flies the plant's vehicles as the built-in model does."""

import pytest

from gcs.config import ConfigError, load_config
from sim_backend.airframe import parse_airframe, unit_torques_Nm
from sim_backend.hil_process import px4_params
from tests.conftest import ROOT

IRIS = (
    "\n".join(
        f"param set-default CA_ROTOR{i}_{k} {v}"
        for i, (px, py, km) in enumerate(
            ((0.1515, 0.245, 0.05), (-0.1515, -0.1875, 0.05), (0.1515, -0.245, -0.05), (-0.1515, 0.1875, -0.05))
        )
        for k, v in (("PX", px), ("PY", py), ("KM", km))
    )
    + "\nparam set-default CA_ROTOR_COUNT 4"
)


def test_the_rate_loop_asks_the_body_for_the_models_bandwidth(tmp_path):
    cfg = load_config(ROOT / "configs" / "emulator.toml")
    v, geometry = cfg.vehicle, parse_airframe(IRIS)
    params = px4_params(cfg, geometry)
    thrust_max = v.mass_kg * cfg.box.gravity_mps2 / (4 * v.thr_hover)
    roll_Nm, _, _ = unit_torques_Nm(geometry, thrust_max)
    # A rate error of 1 rad/s: PX4's normalized torque P, i.e. P * roll_Nm newton-metres on inertia J.
    assert params["MC_ROLLRATE_P"] * roll_Nm / v.inertia_kgm2 == pytest.approx(v.rate_bandwidth_radps)
    assert params["MC_ROLLRATE_I"] * roll_Nm / v.inertia_kgm2 == pytest.approx(v.rate_integral_per_s2)
    assert params["MC_ROLLRATE_D"] == 0.0 and params["MC_ROLL_P"] == v.mc_roll_p
    assert params["MPC_THR_HOVER"] == v.thr_hover


def test_px4_hil_params_win_and_a_bad_name_is_one_line(tmp_path):
    text = (ROOT / "configs" / "emulator.toml").read_text()
    ok = tmp_path / "ok.toml"
    ok.write_text(text + "\n[px4_hil]\nparams = {MC_ROLLRATE_P = 0.15, COM_OF_LOSS_T = 1.0}\n")
    params = px4_params(load_config(ok), parse_airframe(IRIS))
    assert params["MC_ROLLRATE_P"] == 0.15 and params["COM_OF_LOSS_T"] == 1.0
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[px4_hil]\nparams = {"mc_roll_p" = 6.5}\n')
    with pytest.raises(ConfigError, match="px4_hil.params.*PX4 parameter name"):
        load_config(bad)
