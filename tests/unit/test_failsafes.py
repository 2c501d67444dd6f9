"""Failsafe conditions: cones (with wrapping), N-tick counters, geofence, vehicles off their references."""

import math

from gcs.core.failsafes import FailsafeMonitor, Thresholds, limited, outside_cone_rad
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


def check(m, status=OK, angles=INSIDE, tensioned=True, box=(0.0, 2.0), vehicles=((0.0, 4.0),) * 4):
    return m.check(status, angles, tensioned, box, vehicles)


def test_infeasible_allocation_trips_only_after_n_consecutive_ticks():
    m = FailsafeMonitor(Thresholds(infeasible_ticks=5), CONES)
    assert all(check(m, BAD) is None for _ in range(4))
    assert check(m, OK) is None  # one good tick resets the count
    assert all(check(m, BAD) is None for _ in range(4))
    assert "infeasible for 5 ticks" in check(m, BAD)


def test_cable_out_of_its_cone_trips_only_while_tensioned():
    m = FailsafeMonitor(Thresholds(cone_ticks=3, cone_margin_rad=D(5)), CONES)
    out = (D(140), D(85))  # cable 2 ten degrees beyond 75
    assert all(check(m, angles=out, tensioned=False) is None for _ in range(10))
    assert check(m, angles=(D(140), D(78))) is None  # within the margin
    assert check(m, angles=out) is None and check(m, angles=out) is None
    assert "cable 2 angle 85 deg outside" in check(m, angles=out)


def test_geofence_box_and_vehicles():
    m = FailsafeMonitor(Thresholds(geofence_y_m=(-2, 2), geofence_z_m=(0, 5)), CONES)
    assert check(m) is None
    assert "box outside the geofence" in check(m, box=(2.5, 2.0))
    assert "vehicle 3 outside" in check(m, vehicles=[(0, 1), (0, 1), (0, 5.5), None])


def test_a_vehicle_off_its_reference_is_named():
    m = FailsafeMonitor(Thresholds(deviation_m=0.3, deviation_ticks=3), CONES)
    assert m.deviating([0.0, 0.5, None, 0.0]) is None
    assert m.deviating([0.0, 0.5, None, 0.0]) is None
    j, why = m.deviating([0.0, 0.5, 9.0, 0.0])
    assert j == 1 and "vehicle 2: 0.50 m off" in why


def test_setpoints_are_clipped_to_the_tilt_and_thrust_limits():
    inside = VehicleSetpoint(planar_angle_to_q_ned_frd(D(20)), 0.6)
    assert limited(inside, D(35), 0.8) is inside
    out = limited(VehicleSetpoint(planar_angle_to_q_ned_frd(D(-50)), 0.97), D(35), 0.8)
    assert abs(q_ned_frd_to_planar_angle(out.q_NED_FRD) - D(-35)) < 1e-9 and out.thrust_norm == 0.8
