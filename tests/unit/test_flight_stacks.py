"""FlightStacks: the emulator's physics side without sockets (plant + four PX4 models, stepped together)."""

import math

import numpy as np
import pytest

from gcs.config import load_config
from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.px4_modes import Px4Mode
from sim_backend import px4_model as px4
from sim_backend.experiments import ground_plant_state, plant_params_of
from sim_backend.flight_stacks import FlightStacks
from sim_backend.plant import Plant
from tests.conftest import ROOT

NAN = math.nan
LEVEL = planar_angle_to_q_ned_frd(0.0)
ARM = [1.0] + [NAN] * 6
OFFBOARD = [px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *Px4Mode.OFFBOARD.value] + [NAN] * 4


def stacks() -> FlightStacks:
    """Built as ``catenary emulate`` builds its plant (configs/emulator.toml: on the ground, cables slack)."""
    cfg = load_config(ROOT / "configs/emulator.toml")
    params = plant_params_of(cfg)
    return FlightStacks(Plant(params, ground_plant_state(params), 1.0 / cfg.sim.physics_rate_hz))


def stream(s: FlightStacks, j: int, thrust: float, seconds: float) -> None:
    """SET_ATTITUDE_TARGET (level, body rates ignored) to vehicle j at 100 Hz for ``seconds``."""
    for _ in range(round(seconds / 0.01)):
        assert s.attitude_target(j, LEVEL, thrust, px4.RATES_IGNORED)
        s.advance(round(0.01 / s.plant.dt_s))


def fly_offboard(s: FlightStacks, j: int, thrust: float = 0.7) -> None:
    stream(s, j, 0.0, 0.2)  # proof of life first: PX4 refuses ARM in OFFBOARD without it
    assert s.command(j, px4.MAV_CMD_DO_SET_MODE, OFFBOARD).result == px4.MAV_RESULT_ACCEPTED
    assert s.command(j, px4.MAV_CMD_COMPONENT_ARM_DISARM, ARM).result == px4.MAV_RESULT_ACCEPTED
    stream(s, j, thrust, 1.0)


def test_armed_in_offboard_a_vehicle_climbs_on_its_setpoints():
    s = stacks()
    j = 1
    z0 = s.vehicle_state(j).p_W_m[1]
    # PX4 v1.16: while disarmed OFFBOARD is accepted without a stream, but ARM is refused in it.
    assert s.landed(j) and s.command(j, px4.MAV_CMD_DO_SET_MODE, OFFBOARD).result == px4.MAV_RESULT_ACCEPTED
    assert s.command(j, px4.MAV_CMD_COMPONENT_ARM_DISARM, ARM).result == px4.MAV_RESULT_TEMPORARILY_REJECTED
    fly_offboard(s, j)
    v = s.vehicles[j]
    assert v.armed and v.mode is Px4Mode.OFFBOARD and not s.landed(j)
    assert s.vehicle_state(j).p_W_m[1] > z0 + 0.3
    assert all(s.landed(k) and not s.vehicles[k].armed for k in (0, 2, 3))  # the others untouched
    assert s.t_s == pytest.approx(1.2)


@pytest.mark.parametrize("action, fallback", [(4, Px4Mode.LAND), (5, Px4Mode.HOLD)])
def test_setpoints_stopping_fail_over_to_com_obl_rc_act_after_com_of_loss_t(action, fallback):
    s = stacks()
    j = 0
    assert s.set_param(j, "COM_OBL_RC_ACT", action) and s.set_param(j, "COM_OF_LOSS_T", 0.5)
    fly_offboard(s, j)
    last_s = s.vehicles[j].last_setpoint_s
    s.advance(450)
    assert s.vehicles[j].mode is Px4Mode.OFFBOARD
    s.advance(100)
    assert s.vehicles[j].mode is fallback and s.vehicles[j].armed
    t_failsafe = next(t for t, text in s.vehicles[j].events if "setpoints lost" in text)
    assert 0.5 < t_failsafe - last_s <= 0.5 + 0.01 + 1e-9  # the first 100 Hz update after the timeout


def test_many_steps_in_one_call_equal_single_steps():
    a, b = stacks(), stacks()
    for s in (a, b):  # one vehicle on its setpoints, one in Hold, one taking off: every flight-stack path
        fly_offboard(s, 0, 0.65)
        s.command(1, px4.MAV_CMD_COMPONENT_ARM_DISARM, ARM)
        s.command(2, px4.MAV_CMD_COMPONENT_ARM_DISARM, ARM)
        s.command(2, px4.MAV_CMD_NAV_TAKEOFF, [NAN] * 7)
        s.advance(3)  # off the 100 Hz grid
    a.advance(1237)
    for _ in range(1237):
        b.advance(1)
    assert a.t_s == b.t_s
    np.testing.assert_allclose(a.plant.snapshot(), b.plant.snapshot(), rtol=0, atol=1e-9)
    assert [v.mode for v in a.vehicles] == [v.mode for v in b.vehicles]
    assert [v.events for v in a.vehicles] == [v.events for v in b.vehicles]


def test_the_ground_start_rests_the_box_on_both_edges_even_when_they_differ_in_height():
    import dataclasses

    params = plant_params_of(load_config(ROOT / "configs/emulator.toml"))
    c1, c2 = params.contacts
    params = dataclasses.replace(
        params,
        contacts=(dataclasses.replace(c1, p_B_m=(0.55, -0.70)), dataclasses.replace(c2, p_B_m=(-0.45, -0.80))),
    )
    y, z, theta = ground_plant_state(params).box[:3]
    for py, pz in ((0.55, -0.70), (-0.45, -0.80)):
        assert z + math.sin(theta) * py + math.cos(theta) * pz == pytest.approx(params.ground_z_m, abs=1e-12)
