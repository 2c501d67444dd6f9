"""A vehicle whose estimator lost its position in flight (PX4 v1.16 after its GPS stops: EKF2 dead-reckons
for EKF2_NOAID_TOUT, then xy_valid lapses while OFFBOARD attitude flies on): the GCS notices from SYS_STATUS
and ESTIMATOR_STATUS and the team descends without it. Pure and in-process, well under a second."""

from __future__ import annotations

from dataclasses import replace

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.mission import Phase
from gcs.core.mission_io import CommandKind
from gcs.core.types import EstimatorPosition
from gcs.flight.runtime import vehicle_input
from tests.unit.test_failsafes import monitor
from tests.unit.test_mission_step import config, phases, world
from tests.unit.test_px4_preflight import PX4_ENABLED, PX4_HEALTH, PX4_PRESENT, sys_status
from tests.unit.test_runtime_out_of_plane import FakeLink
from vehicle_bridge.decode import apply_message, estimator_position
from vehicle_bridge.link import VehicleTelemetry

XY = mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
Z = mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
HEALTHY = EstimatorPosition(True, True)
NO_XY = EstimatorPosition(False, True, "XY_POSITION_CONTROL unhealthy")
IN_FLIGHT = 0x37F  # PX4 v1.16's converged EKF2 moving (0x3ff at rest: CONST_POS_MODE)
DEAD_RECKONED = IN_FLIGHT & ~(
    mavlink2.ESTIMATOR_VELOCITY_HORIZ
    | mavlink2.ESTIMATOR_POS_HORIZ_REL
    | mavlink2.ESTIMATOR_POS_HORIZ_ABS
    | mavlink2.ESTIMATOR_PRED_POS_HORIZ_REL
    | mavlink2.ESTIMATOR_PRED_POS_HORIZ_ABS
)


# -- the condition (gcs.core.failsafes) -----------------------------------------------------------
def test_a_position_lost_for_the_threshold_is_reported_and_a_shorter_loss_is_not():
    m = monitor(estimator_loss_s=0.5)
    assert m.position_lost(0.0, 2, HEALTHY) is None
    assert m.position_lost(1.0, 2, NO_XY) is None
    assert m.position_lost(1.4, 2, NO_XY) is None  # 0.4 s
    assert m.position_lost(1.5, 2, HEALTHY) is None  # back: the clock restarts
    assert m.position_lost(1.6, 2, NO_XY) is None
    assert m.position_lost(2.0, 2, NO_XY) is None
    assert m.position_lost(2.1, 2, NO_XY) == "estimator lost its position (XY_POSITION_CONTROL unhealthy) for 0.5 s"
    assert m.position_lost(2.1, 1, HEALTHY) is None  # per vehicle


def test_a_vertical_loss_counts_and_not_reported_is_never_judged():
    m = monitor(estimator_loss_s=0.5)
    no_z = EstimatorPosition(True, False, "Z_ALTITUDE_CONTROL unhealthy")
    assert m.position_lost(0.0, 0, no_z) is None
    assert m.position_lost(0.6, 0, no_z) == "estimator lost its position (Z_ALTITUDE_CONTROL unhealthy) for 0.6 s"
    assert all(m.position_lost(t, 3, None) is None for t in (0.0, 1.0, 10.0))


# -- the mission step ---------------------------------------------------------------------------
def _tracking(w) -> bool:
    return w.core.phase is Phase.TRACK


def test_a_vehicle_without_a_position_in_flight_is_landed_and_the_team_descends():
    w = world()
    w.estimator = [HEALTHY] * 4
    w.run(until=_tracking)
    w.estimator[2] = NO_XY  # vehicle 3
    t0 = w.t_s
    core = w.run(until=lambda w: w.core.failsafes)
    assert core.failsafes == [
        "vehicle 3: estimator lost its position (XY_POSITION_CONTROL unhealthy) for 0.5 s; team descent without it"
    ]
    assert w.t_s - t0 >= 0.5 and w.t_s - t0 < 0.6
    out = w.outputs[-1]
    assert [(c.kind, c.vehicles) for c in out.commands] == [(CommandKind.LAND, (2,))]
    assert [e.vehicle for e in out.events if e.kind == "failsafe"] == [3]
    assert out.phase is Phase.DESCEND and 2 in core.lost
    core = w.run()
    assert phases(core)[-4:] == ["descend", "release", "land", "done"]
    assert all(out.setpoints[2] is None for out in w.outputs[-50:])


def test_a_loss_shorter_than_the_threshold_does_not_stop_the_mission():
    w = world(config(estimator_loss_s=0.5))
    w.estimator = [HEALTHY] * 4
    w.run(until=_tracking)
    w.estimator[0] = NO_XY
    for _ in range(20):  # 0.4 s at 50 Hz
        w.step()
    w.estimator[0] = HEALTHY
    core = w.run()
    assert core.failsafes == [] and phases(core)[-1] == "done"


def test_not_reported_or_unhealthy_only_before_arming_is_not_a_failsafe():
    """Preflight judges the estimator on the ground; in flight only from arming on."""
    w = world()
    w.estimator = [NO_XY] * 4  # through the idle stream and OFFBOARD: not judged yet
    w.run(until=lambda w: w.core.phase is Phase.ARM)
    w.estimator = [None] * 4  # then nothing reported (no SYS_STATUS nor ESTIMATOR_STATUS): never judged
    core = w.run()
    assert core.failsafes == [] and phases(core)[-1] == "done"


# -- what the runtime feeds it (vehicle_bridge.decode, gcs.flight.runtime) ------------------------
def _in_flight(health: int, flags: int) -> VehicleTelemetry:
    t = apply_message(VehicleTelemetry(3), "SYS_STATUS", sys_status(PX4_PRESENT, PX4_ENABLED, health), 0.0)
    est = mavlink2.MAVLink_estimator_status_message(0, flags, 0, 0, 0, 0, 0, 0, 0, 0)
    return apply_message(t, "ESTIMATOR_STATUS", est, 0.0)


def test_px4s_estimator_in_flight_decodes_as_a_position_or_its_loss():
    assert estimator_position(VehicleTelemetry(3)) is None  # nothing reported yet
    assert estimator_position(_in_flight(PX4_HEALTH, IN_FLIGHT)) == HEALTHY
    assert estimator_position(_in_flight(PX4_HEALTH, 0x3FF)) == HEALTHY  # at rest (CONST_POS_MODE)
    # GPS lost, EKF2_NOAID_TOUT later: both say the horizontal position is gone, the height stays.
    assert estimator_position(_in_flight(PX4_HEALTH & ~XY, DEAD_RECKONED)) == EstimatorPosition(
        False, True, "XY_POSITION_CONTROL unhealthy, ESTIMATOR_STATUS lacks POS_HORIZ_REL"
    )
    no_z = estimator_position(_in_flight(PX4_HEALTH & ~Z, IN_FLIGHT & ~mavlink2.ESTIMATOR_POS_VERT_ABS))
    assert no_z == EstimatorPosition(True, False, "Z_ALTITUDE_CONTROL unhealthy, ESTIMATOR_STATUS lacks POS_VERT_ABS")


def test_either_message_alone_judges_it():
    sys_only = apply_message(
        VehicleTelemetry(3), "SYS_STATUS", sys_status(PX4_PRESENT, PX4_ENABLED, PX4_HEALTH & ~XY), 0
    )
    assert estimator_position(sys_only) == NO_XY  # ESTIMATOR_STATUS refused
    est = mavlink2.MAVLink_estimator_status_message(0, DEAD_RECKONED, 0, 0, 0, 0, 0, 0, 0, 0)
    flags_only = apply_message(VehicleTelemetry(3), "ESTIMATOR_STATUS", est, 0.0)
    assert estimator_position(flags_only) == EstimatorPosition(False, True, "ESTIMATOR_STATUS lacks POS_HORIZ_REL")
    # A sensor that is present but not enabled is not the estimator's verdict.
    disabled = sys_status(PX4_PRESENT, PX4_ENABLED & ~XY, PX4_HEALTH & ~XY)
    assert estimator_position(apply_message(VehicleTelemetry(3), "SYS_STATUS", disabled, 0)) == HEALTHY


def test_vehicle_input_carries_the_estimators_position():
    assert vehicle_input(FakeLink(_in_flight(PX4_HEALTH & ~XY, DEAD_RECKONED)), 1.0).estimator == replace(
        NO_XY, why="XY_POSITION_CONTROL unhealthy, ESTIMATOR_STATUS lacks POS_HORIZ_REL"
    )
    assert vehicle_input(FakeLink(VehicleTelemetry(3)), 1.0).estimator is None
