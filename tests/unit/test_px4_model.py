"""The PX4 behaviour model on its own: arming, modes, offboard rules, failsafes, parameters."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.px4_modes import PX4_FORCE_DISARM_MAGIC, Px4Mode
from gcs.core.types import VehicleState
from sim_backend import px4_model as px4
from sim_backend.px4_model import Px4Vehicle

NAN = math.nan
GROUND = VehicleState(0.0, (0.0, 0.1), (0.0, 0.0), 0.0, 0.0)
AIR = VehicleState(0.0, (0.0, 2.0), (0.0, 0.0), 0.0, 0.0)
Q0 = planar_angle_to_q_ned_frd(0.0)


# The names the model's MAVLink values go by (pymavlink's); the model cannot import pymavlink (it is pure).
MAVLINK_PREFIXES = ("MAV_", "ATTITUDE_TARGET_TYPEMASK_", "POSITION_TARGET_TYPEMASK_")


def test_mavlink_values_typed_into_the_model_match_pymavlinks_enums():
    typed = {n: v for n, v in vars(px4).items() if n.startswith(MAVLINK_PREFIXES) and isinstance(v, int)}
    assert len(typed) >= 25  # the whole block, not a stray few
    assert {n: getattr(mavlink2, n, None) for n in typed} == typed


def vehicle() -> Px4Vehicle:
    return Px4Vehicle(sysid=2, mass_kg=0.5, ground_z_m=0.0)


def arm(v, now=0.0, landed=True):
    return v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, [1, NAN, NAN, NAN, NAN, NAN, NAN], now, GROUND, landed).result


def set_mode(v, main, sub, now):
    return v.command(px4.MAV_CMD_DO_SET_MODE, [1, main, sub, NAN, NAN, NAN, NAN], now, GROUND, True).result


def test_arming_is_acknowledged_idempotent_and_shown_in_the_heartbeat():
    v = vehicle()
    assert v.base_mode & 128 == 0 and v.system_status == px4.MAV_STATE_STANDBY
    assert arm(v) == px4.MAV_RESULT_ACCEPTED
    assert arm(v, 0.5) == px4.MAV_RESULT_ACCEPTED  # MAVSDK retries: the same answer
    assert v.armed and v.base_mode & 128 and v.system_status == px4.MAV_STATE_ACTIVE
    assert v.params["MAV_SYS_ID"] == 2


def test_nan_arm_parameter_is_denied_not_a_crash():
    v = vehicle()
    assert v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_DENIED
    assert v.command(px4.MAV_CMD_DO_SET_MODE, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_DENIED
    assert v.command(12345, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_UNSUPPORTED


def test_disarm_in_the_air_needs_force():
    v = vehicle()
    arm(v)
    assert v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, [0] + [NAN] * 6, 1.0, AIR, False).result == px4.MAV_RESULT_DENIED
    forced = [0, PX4_FORCE_DISARM_MAGIC] + [NAN] * 5
    assert v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, forced, 1.0, AIR, False).result == px4.MAV_RESULT_ACCEPTED
    assert not v.armed


def test_offboard_needs_a_fresh_setpoint_stream():
    v = vehicle()
    assert set_mode(v, 6, 0, 0.0) == px4.MAV_RESULT_TEMPORARILY_REJECTED
    assert v.attitude_target(Q0, 0.6, 0x07, 0.5)
    assert set_mode(v, 6, 0, 1.0) == px4.MAV_RESULT_ACCEPTED
    assert v.mode is Px4Mode.OFFBOARD and v.custom_mode_word() == 6 << 16


def test_setpoints_with_everything_ignored_or_nan_are_not_proof_of_life():
    v = vehicle()
    assert not v.attitude_target(Q0, 0.5, 0x07 | 128, 0.0)
    assert not v.attitude_target((NAN, 0, 0, 0), 0.5, 0x07, 0.0)
    assert not v.attitude_target(Q0, NAN, 0x07, 0.0)
    assert set_mode(v, 6, 0, 0.1) == px4.MAV_RESULT_TEMPORARILY_REJECTED


@pytest.mark.parametrize("action, expected", [(5.0, Px4Mode.HOLD), (4.0, Px4Mode.LAND)])
def test_offboard_loss_fails_over_by_parameter(action, expected):
    v = vehicle()
    v.set_param("COM_OBL_RC_ACT", action)
    arm(v)
    v.attitude_target(Q0, 0.6, 0x07, 0.0)
    set_mode(v, 6, 0, 0.0)
    assert v.update(0.5, 0.01, AIR, False) is not None and v.mode is Px4Mode.OFFBOARD
    v.update(1.2, 0.01, AIR, False)  # 1.2 s since the last setpoint > COM_OF_LOSS_T
    assert v.mode is expected


def test_com_of_loss_t_changes_when_the_failsafe_fires():
    v = vehicle()
    assert v.set_param("COM_OF_LOSS_T", 3.0)
    arm(v)
    v.attitude_target(Q0, 0.6, 0x07, 0.0)
    set_mode(v, 6, 0, 0.0)
    v.update(2.0, 0.01, AIR, False)
    assert v.mode is Px4Mode.OFFBOARD
    assert not v.set_param("NOT_A_PARAM", 1.0) and not v.set_param("MC_ROLL_P", NAN)


def test_auto_disarm_without_takeoff_and_after_landing():
    v = vehicle()
    arm(v, 0.0)
    v.update(9.0, 0.01, GROUND, True)
    assert v.armed
    v.update(10.5, 0.01, GROUND, True)
    assert not v.armed
    arm(v, 20.0)
    v.update(21.0, 0.01, AIR, False)  # took off
    v.update(25.0, 0.01, GROUND, True)
    assert v.armed
    v.update(27.5, 0.01, GROUND, True)
    assert not v.armed


def test_hold_and_land_fly_the_position_loop():
    v = vehicle()
    arm(v)
    v.update(0.1, 0.01, AIR, False)
    hold = v.update(0.2, 0.01, VehicleState(0.2, (0.0, 1.9), (0.0, 0.0), 0.0, 0.0), False)
    assert hold.thrust_norm > v.params["MPC_THR_HOVER"]  # below its hold point: climbs back
    v.command(px4.MAV_CMD_NAV_LAND, [NAN] * 7, 0.3, AIR, False)
    land = v.update(0.4, 0.01, AIR, False)
    assert v.mode is Px4Mode.LAND and land.thrust_norm < v.params["MPC_THR_HOVER"]
    # a higher hover-thrust parameter gives more thrust for the same state
    v.set_param("MPC_THR_HOVER", 0.6)
    assert v.update(0.5, 0.01, AIR, False).thrust_norm > land.thrust_norm


def test_rtl_lands_where_it_is_and_unknown_modes_are_unsupported():
    v = vehicle()
    arm(v)
    assert set_mode(v, 4, 5, 0.1) == px4.MAV_RESULT_ACCEPTED and v.mode is Px4Mode.LAND
    assert set_mode(v, 4, 4, 0.2) == px4.MAV_RESULT_UNSUPPORTED  # AUTO.MISSION: nothing to fly
    assert set_mode(v, 3, 1, 0.3) == px4.MAV_RESULT_DENIED  # POSCTL.ORBIT is POSCTL: needs RC
