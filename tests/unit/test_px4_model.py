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
MAVLINK_PREFIXES = ("MAV_", "MAVLINK_MSG_ID_", "ATTITUDE_TARGET_TYPEMASK_", "POSITION_TARGET_TYPEMASK_")


def test_mavlink_values_typed_into_the_model_match_pymavlinks_enums():
    typed = {n: v for n, v in vars(px4).items() if n.startswith(MAVLINK_PREFIXES) and isinstance(v, int)}
    assert len(typed) >= 25  # the whole block, not a stray few
    assert {n: getattr(mavlink2, n, None) for n in typed} == typed


def vehicle() -> Px4Vehicle:
    return Px4Vehicle(sysid=2, mass_kg=0.5, ground_z_m=0.0)


def arm(v, now=0.0, landed=True):
    return v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, [1, NAN, NAN, NAN, NAN, NAN, NAN], now, GROUND, landed).result


def disarm(v, now=0.0, landed=True, force=NAN):
    return v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, [0, force] + [NAN] * 5, now, GROUND, landed).result


def set_mode(v, main, sub, now):
    return v.command(px4.MAV_CMD_DO_SET_MODE, [1, main, sub, NAN, NAN, NAN, NAN], now, GROUND, True).result


def texts(v) -> list[str]:
    return [text for _, text in v.take_texts()]


def offboard_armed(v, now=0.0) -> None:
    """Setpoints, OFFBOARD, ARM: the GCS's sequence (PX4 accepts it)."""
    assert v.attitude_target(Q0, 0.6, 0x07, now)
    assert set_mode(v, 6, 0, now) == px4.MAV_RESULT_ACCEPTED
    assert arm(v, now) == px4.MAV_RESULT_ACCEPTED


def test_arming_is_acknowledged_idempotent_and_shown_in_the_heartbeat():
    v = vehicle()
    assert v.mode is Px4Mode.HOLD and v.base_mode == 29 and v.system_status(0.0) == px4.MAV_STATE_STANDBY
    assert arm(v) == px4.MAV_RESULT_ACCEPTED
    assert arm(v, 0.5) == px4.MAV_RESULT_ACCEPTED  # MAVSDK retries: the same answer
    assert v.armed and v.base_mode == 157 and v.system_status(0.5) == px4.MAV_STATE_ACTIVE
    assert texts(v) == ["Armed by external command"]  # once
    assert v.params["MAV_SYS_ID"] == 2


def test_nan_arm_parameter_is_denied_not_a_crash():
    v = vehicle()
    assert v.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_DENIED
    assert v.command(px4.MAV_CMD_DO_SET_MODE, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_DENIED
    assert v.command(12345, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_UNSUPPORTED


def test_heartbeat_interval_is_refused_others_accepted():
    v = vehicle()
    interval = px4.MAV_CMD_SET_MESSAGE_INTERVAL
    assert v.command(interval, [0, 100000], 0.0, GROUND, True).result == px4.MAV_RESULT_FAILED
    assert v.command(interval, [0, -1], 0.0, GROUND, True).result == px4.MAV_RESULT_FAILED
    assert v.command(interval, [32, 100000], 0.0, GROUND, True).result == px4.MAV_RESULT_ACCEPTED


def test_disarm_in_the_air_needs_force():
    v = vehicle()
    arm(v)
    v.update(0.5, 0.01, AIR, False)  # the land detector sees the takeoff
    assert texts(v) == ["Armed by external command", "Takeoff detected"]
    assert disarm(v, 1.0, landed=False) == px4.MAV_RESULT_TEMPORARILY_REJECTED
    assert texts(v) == ["Disarming denied: not landed"]
    assert disarm(v, 1.0, landed=False, force=PX4_FORCE_DISARM_MAGIC) == px4.MAV_RESULT_ACCEPTED
    assert not v.armed and texts(v) == ["Disarmed by external command"]


def test_offboard_is_accepted_disarmed_without_a_stream_but_arm_is_refused():
    v = vehicle()
    assert set_mode(v, 6, 0, 0.0) == px4.MAV_RESULT_ACCEPTED  # PX4 v1.16: any mode while disarmed
    assert v.mode is Px4Mode.OFFBOARD and v.custom_mode_word() == 6 << 16
    assert v.base_mode == 1 and v.system_status(0.0) == px4.MAV_STATE_UNINIT  # no setpoint ever: no flags
    assert arm(v, 0.5) == px4.MAV_RESULT_TEMPORARILY_REJECTED and not v.armed
    assert texts(v) == ["Arming denied: Resolve system health failures first"]
    assert v.attitude_target(Q0, 0.6, 0x07, 1.0)
    assert v.base_mode == 17 and v.system_status(1.0) == px4.MAV_STATE_STANDBY
    assert arm(v, 1.5) == px4.MAV_RESULT_ACCEPTED and v.base_mode == 145
    assert v.system_status(1.5) == px4.MAV_STATE_ACTIVE


def test_armed_offboard_needs_a_fresh_stream_and_position_an_rc():
    v = vehicle()
    arm(v)
    texts(v)
    assert set_mode(v, 6, 0, 0.1) == px4.MAV_RESULT_TEMPORARILY_REJECTED and v.mode is Px4Mode.HOLD
    assert set_mode(v, 3, 0, 0.1) == px4.MAV_RESULT_TEMPORARILY_REJECTED
    assert texts(v) == [
        "Switching to Offboard is currently not available",
        "Switching to Position is currently not available",
    ]
    assert v.attitude_target(Q0, 0.6, 0x07, 0.2)
    assert set_mode(v, 6, 0, 0.3) == px4.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("mode", [(4, 6), (3, 0)])
def test_land_and_position_are_accepted_disarmed_but_refuse_arming(mode):
    v = vehicle()
    assert set_mode(v, *mode, 0.0) == px4.MAV_RESULT_ACCEPTED
    assert v.system_status(0.0) == px4.MAV_STATE_UNINIT
    assert arm(v, 0.1) == px4.MAV_RESULT_TEMPORARILY_REJECTED


def test_takeoff_and_land_are_accepted_disarmed_with_texts():
    v = vehicle()
    assert v.command(px4.MAV_CMD_NAV_TAKEOFF, [NAN] * 7, 0.0, GROUND, True).result == px4.MAV_RESULT_ACCEPTED
    assert v.mode is Px4Mode.TAKEOFF and v.base_mode == 29
    assert v.command(px4.MAV_CMD_NAV_LAND, [NAN] * 7, 0.1, GROUND, True).result == px4.MAV_RESULT_ACCEPTED
    assert v.mode is Px4Mode.LAND
    assert texts(v) == ["Using default takeoff altitude: 2.5 m", "Landing at current position"]


def test_setpoints_with_everything_ignored_or_nan_are_not_proof_of_life():
    v = vehicle()
    assert not v.attitude_target(Q0, 0.5, 0x07 | 128, 0.0)
    assert not v.attitude_target((NAN, 0, 0, 0), 0.5, 0x07, 0.0)
    assert not v.attitude_target(Q0, NAN, 0x07, 0.0)
    set_mode(v, 6, 0, 0.1)
    assert arm(v, 0.1) == px4.MAV_RESULT_TEMPORARILY_REJECTED


def test_px4_defaults():
    d = px4.DEFAULT_PARAMS
    assert (d["COM_OBL_RC_ACT"], d["MPC_Z_VEL_MAX_DN"], d["MPC_LAND_SPEED"], d["COM_DISARM_PRFLT"]) == (0, 1.5, 0.7, 10)
    assert (d["MC_ROLL_P"], d["COM_OF_LOSS_T"], d["COM_DISARM_LAND"], d["MPC_LAND_CRWL"]) == (6.5, 1.0, 2.0, 0.3)


@pytest.mark.parametrize(
    "action, expected, base_mode", [(0, Px4Mode.POSCTL, 209), (5, Px4Mode.HOLD, 157), (4, Px4Mode.LAND, 157)]
)
def test_offboard_loss_fails_over_by_parameter_and_the_stream_brings_offboard_back(action, expected, base_mode):
    v = vehicle()
    v.set_param("COM_OBL_RC_ACT", action)
    offboard_armed(v)
    v.update(0.1, 0.01, AIR, False)
    assert v.update(0.5, 0.01, AIR, False) is not None and v.mode is Px4Mode.OFFBOARD
    texts(v)
    v.update(1.2, 0.01, AIR, False)  # 1.2 s since the last setpoint > COM_OF_LOSS_T
    assert v.mode is expected and v.base_mode == base_mode and v.system_status(1.2) == px4.MAV_STATE_CRITICAL
    assert texts(v) == ["Failsafe activated"]
    v.update(2.0, 0.01, AIR, False)
    assert v.mode is expected
    assert v.attitude_target(Q0, 0.6, 0x07, 2.5)  # the stream resumes
    v.update(2.51, 0.01, AIR, False)
    assert v.mode is Px4Mode.OFFBOARD and v.system_status(2.51) == px4.MAV_STATE_ACTIVE and v.base_mode == 145


def test_a_mode_chosen_in_the_failsafe_ends_it():
    v = vehicle()
    v.set_param("COM_OBL_RC_ACT", 5)
    offboard_armed(v)
    v.update(0.1, 0.01, AIR, False)
    v.update(1.2, 0.01, AIR, False)
    assert v.failsafe and set_mode(v, 4, 6, 1.3) == px4.MAV_RESULT_ACCEPTED  # Land
    v.attitude_target(Q0, 0.6, 0x07, 1.4)
    v.update(1.5, 0.01, AIR, False)
    assert v.mode is Px4Mode.LAND and not v.failsafe


def test_com_of_loss_t_changes_when_the_failsafe_fires():
    v = vehicle()
    assert v.set_param("COM_OF_LOSS_T", 3.0)
    offboard_armed(v)
    v.update(2.0, 0.01, AIR, False)
    assert v.mode is Px4Mode.OFFBOARD
    assert not v.set_param("NOT_A_PARAM", 1.0) and not v.set_param("MC_ROLL_P", NAN)


def test_auto_disarm_without_takeoff_and_after_landing_seen_by_the_land_detector():
    v = vehicle()
    arm(v, 0.0)
    v.update(11.0, 0.01, GROUND, True)
    assert v.armed  # PX4: about 11.2 s for COM_DISARM_PRFLT 10
    v.update(11.3, 0.01, GROUND, True)
    assert not v.armed and texts(v)[-1] == "Disarmed by auto preflight disarming"
    arm(v, 20.0)
    v.update(21.0, 0.01, AIR, False)  # took off
    assert v.landed_state(False) == px4.MAV_LANDED_STATE_IN_AIR
    v.update(25.0, 0.01, GROUND, True)  # touchdown: the detector is seconds behind
    assert v.armed and not v.land_detected and v.landed_state(True) == px4.MAV_LANDED_STATE_IN_AIR
    v.update(25.0 + px4.LAND_DETECT_DELAY_S, 0.01, GROUND, True)
    assert v.land_detected and v.landed_state(True) == px4.MAV_LANDED_STATE_ON_GROUND
    v.update(26.0 + px4.LAND_DETECT_DELAY_S, 0.01, GROUND, True)
    assert v.armed
    v.update(27.0 + px4.LAND_DETECT_DELAY_S, 0.01, GROUND, True)
    assert not v.armed
    assert texts(v)[-3:] == ["Takeoff detected", "Landing detected", "Disarmed by landing"]


def test_after_a_disarm_the_mode_is_the_last_chosen_that_allows_arming():
    v = vehicle()
    offboard_armed(v)
    v.update(0.5, 0.01, AIR, False)
    assert v.command(px4.MAV_CMD_NAV_LAND, [NAN] * 7, 1.0, AIR, False).result == px4.MAV_RESULT_ACCEPTED
    assert v.mode is Px4Mode.LAND and v.base_mode == 157
    for t in (5.0, 5.0 + px4.LAND_DETECT_DELAY_S, 7.1 + px4.LAND_DETECT_DELAY_S):  # touchdown, detected, +2 s
        v.update(t, 0.01, GROUND, True)
    assert not v.armed and v.mode is Px4Mode.OFFBOARD  # PX4 v1.16: the intended mode, not Hold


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


def test_land_slows_to_the_crawl_speed_near_the_ground():
    v = vehicle()
    arm(v)
    v.command(px4.MAV_CMD_NAV_LAND, [NAN] * 7, 0.1, AIR, False)
    # descending at MPC_LAND_SPEED: high up that is the target (no correction), near the ground too fast
    high = v.update(0.2, 0.01, VehicleState(0.2, (0.0, 2.0), (0.0, -0.7), 0.0, 0.0), False)
    low = v.update(0.3, 0.01, VehicleState(0.3, (0.0, 0.5), (0.0, -0.7), 0.0, 0.0), False)
    assert high.thrust_norm == pytest.approx(v.params["MPC_THR_HOVER"], abs=0.01)
    assert low.thrust_norm > high.thrust_norm + 0.05  # braking to MPC_LAND_CRWL


def test_rtl_lands_where_it_is_and_unknown_modes_are_unsupported():
    v = vehicle()
    arm(v)
    assert set_mode(v, 4, 5, 0.1) == px4.MAV_RESULT_ACCEPTED and v.mode is Px4Mode.LAND
    assert set_mode(v, 4, 4, 0.2) == px4.MAV_RESULT_UNSUPPORTED  # AUTO.MISSION: nothing to fly
    assert set_mode(v, 3, 1, 0.3) == px4.MAV_RESULT_TEMPORARILY_REJECTED  # POSCTL.ORBIT is POSCTL: needs RC
