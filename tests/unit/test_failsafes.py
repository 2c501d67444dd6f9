"""Failsafe conditions: cones (with wrapping), N-tick counters, geofence, vehicles off their references."""

import math
from dataclasses import replace

from gcs.core.failsafes import FailsafeMonitor, Limits, Thresholds, limited, outside_cone_rad
from gcs.core.frames import planar_angle_to_q_ned_frd, q_ned_frd_to_planar_angle
from gcs.core.types import AllocationStatus, Cone, VehicleSetpoint

D = math.radians
CONES = (Cone(D(115), D(165)), Cone(D(25), D(75)))
OK, BAD = AllocationStatus.OPTIMAL, AllocationStatus.INFEASIBLE_BEST_EFFORT
INSIDE = (D(140), D(50))


def test_cone_distance_wraps_at_pi():
    cone = Cone(D(150), D(200))  # across +-180 deg
    assert outside_cone_rad(D(-170), cone) == 0.0  # -170 = 190 deg, inside
    assert abs(math.degrees(outside_cone_rad(D(-150), cone)) - 10.0) < 1e-9  # 210 deg
    assert abs(math.degrees(outside_cone_rad(D(140), cone)) - 10.0) < 1e-9


TH = Thresholds(
    infeasible_ticks=50,
    cone_margin_rad=D(5),
    cone_ticks=25,
    deviation_m=0.3,
    deviation_ticks=20,
    saturation_s=1.0,
    lift_clearance_m=0.2,
)
LIMITS = Limits(geofence_y_m=(-20.0, 20.0), geofence_z_m=(-5.0, 15.0), thrust_max_norm=0.95, tilt_max_rad=D(60))


def monitor(limits=LIMITS, **changes):
    return FailsafeMonitor(replace(TH, **changes), limits, CONES)


def check(m, status=OK, allocated=INSIDE, measured=INSIDE, box=(0.0, 2.0), vehicles=((0.0, 4.0),) * 4):
    return m.check(status, allocated, measured, box, vehicles)


def test_infeasible_allocation_trips_only_after_n_consecutive_ticks():
    m = monitor(infeasible_ticks=5)
    assert all(check(m, BAD) is None for _ in range(4))
    assert check(m, OK) is None  # one good tick resets the count
    assert all(check(m, BAD) is None for _ in range(4))
    assert "infeasible for 5 ticks" in check(m, BAD)


def test_a_measured_cable_out_of_its_cone_trips_only_when_judged():
    m = monitor(cone_ticks=3)
    out = (D(140), D(85))  # cable 2 ten degrees beyond 75
    assert all(check(m, measured=(None, None)) is None for _ in range(10))  # not carrying the box
    assert check(m, measured=(D(140), D(78))) is None  # within the margin
    assert check(m, measured=out) is None and check(m, measured=out) is None
    assert "measured cable 2 angle 85 deg outside" in check(m, measured=out)


def test_the_allocated_angle_trips_before_the_measured_one():
    m = monitor(cone_ticks=2)
    assert check(m, allocated=(D(90), D(50))) is None
    assert check(m, allocated=(D(90), D(50))).startswith("allocated cable 1 angle 90 deg outside")
    assert check(monitor(), allocated=(None, None)) is None  # no pull asked: nothing to judge


def test_a_nan_angle_is_outside_its_cone():
    assert math.isnan(outside_cone_rad(math.nan, CONES[0]))
    m = monitor(cone_ticks=2)
    check(m, measured=(math.nan, D(50)))
    assert "measured cable 1" in check(m, measured=(math.nan, D(50)))


def test_geofence_box_and_vehicles():
    m = monitor(Limits(geofence_y_m=(-2, 2), geofence_z_m=(0, 5), thrust_max_norm=0.95, tilt_max_rad=D(60)))
    assert check(m) is None
    assert "box outside the geofence" in check(m, box=(2.5, 2.0))
    assert "vehicle 3 outside" in check(m, vehicles=[(0, 1), (0, 1), (0, 5.5), None])
    assert "vehicle 1 outside" in check(m, vehicles=[(math.nan, 1), (0, 1), (0, 1), None])


def test_a_vehicle_off_its_reference_is_named():
    m = monitor(deviation_m=0.3, deviation_ticks=3)
    assert m.deviating([0.0, 0.5, None, 0.0]) is None
    assert m.deviating([0.0, 0.5, None, 0.0]) is None
    j, why = m.deviating([0.0, 0.5, 9.0, 0.0])
    assert j == 1 and "vehicle 2: 0.50 m off" in why


def test_thrust_at_its_limit_for_saturation_s_is_reported():
    m = monitor(saturation_s=1.0)
    assert m.saturated(0.0, [0.5, 0.95, 0.5, None]) is None and m.saturating(1)
    assert m.saturated(0.5, [0.5, 0.95, 0.5, None]) is None
    assert m.saturated(0.6, [0.5, 0.90, 0.5, None]) is None and not m.saturating(1)  # a tick below resets it
    assert m.saturated(0.7, [0.5, 0.95, 0.5, None]) is None
    assert m.saturated(1.7, [0.5, 0.95, 0.5, None]) == "thrust saturated: vehicle 2 at the 0.95 limit for 1.0 s"


def test_setpoints_are_clipped_to_the_tilt_and_thrust_limits():
    inside = VehicleSetpoint(planar_angle_to_q_ned_frd(D(20)), 0.6)
    assert limited(inside, D(35), 0.8) is inside
    out = limited(VehicleSetpoint(planar_angle_to_q_ned_frd(D(-50)), 0.97), D(35), 0.8)
    assert abs(q_ned_frd_to_planar_angle(out.q_NED_FRD) - D(-35)) < 1e-9 and out.thrust_norm == 0.8


def test_a_non_finite_setpoint_is_refused_never_clipped_into_a_tilt():
    """Once a NaN attitude came out as a 60 deg tilt with the thrust kept: now nothing is sent."""
    nan, inf = math.nan, math.inf
    for sp in (
        VehicleSetpoint((nan, nan, nan, nan), 0.6),
        VehicleSetpoint((1.0, 0.0, nan, 0.0), 0.6),
        VehicleSetpoint(planar_angle_to_q_ned_frd(D(10)), nan),
        VehicleSetpoint(planar_angle_to_q_ned_frd(D(10)), inf),
        VehicleSetpoint((inf, 0.0, 0.0, 0.0), 0.5),
    ):
        assert limited(sp, D(35), 0.8) is None, sp
