"""The sensors PX4 gets from the plant (sim_backend/hil_sensors.py): what a real IMU, magnetometer,
barometer and GPS would read in the same state, and repeatable noise."""

import math

import numpy as np
import pytest

from gcs.core.frames import attitude_q_ned_frd
from gcs.core.geodesy import GeoPoint, offset_neu_m
from sim_backend.hil_sensors import MagneticField, SensorNoise, VehicleSensors, isa_pressure_hpa, rotation_NB

HOME = GeoPoint(47.397742, 8.545594, 488.0)
FIELD = MagneticField(0.48, 63.5, 3.0)
G = 9.80665
LEVEL = (1.0, 0.0, 0.0, 0.0)
QUIET = SensorNoise(1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9)


def sensors(noise=QUIET, seed=0):
    return VehicleSensors(HOME, FIELD, noise, G, seed)


def test_an_accelerometer_at_rest_reads_minus_g_along_its_down_axis_whatever_the_heading():
    for yaw in (0.0, 1.0, -2.5):
        q = attitude_q_ned_frd(0.0, 0.0, yaw)
        r = sensors().imu(q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        assert r.accel_FRD_mps2 == pytest.approx((0.0, 0.0, -G), abs=1e-6)


def test_a_rolled_vehicle_hovering_feels_its_thrust_along_its_own_axis():
    # The planar tilt phi = 0.3 rad leans the thrust axis west (b3 = (-sin phi, cos phi) in y, z), so the
    # vehicle accelerates west at g tan(phi): its specific force is along its own -z only.
    phi = 0.3
    q = attitude_q_ned_frd(phi, 0.0, 0.0)
    r = sensors().imu(q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, -G * math.tan(phi), 0.0))
    fx, fy, fz = r.accel_FRD_mps2
    assert fx == pytest.approx(0.0, abs=1e-6) and fy == pytest.approx(0.0, abs=1e-6)
    assert fz == pytest.approx(-G / math.cos(phi), rel=1e-9)


def test_the_magnetometer_reads_the_home_field_rotated_into_the_body():
    north, east, down = FIELD.ned_gauss()
    assert math.hypot(north, east, down) == pytest.approx(0.48)
    assert math.degrees(math.atan2(down, math.hypot(north, east))) == pytest.approx(63.5)
    assert math.degrees(math.atan2(east, north)) == pytest.approx(3.0)
    q = attitude_q_ned_frd(0.2, -0.1, 0.7)
    m = sensors().imu(q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)).mag_FRD_gauss
    assert rotation_NB(q) @ np.array(m) == pytest.approx([north, east, down], abs=1e-6)


def test_the_barometer_falls_by_about_0_12_hpa_per_metre_near_the_ground():
    low = sensors().imu(LEVEL, (0, 0, 0), (0.0, 0.0, 0.0), (0, 0, 0))
    high = sensors().imu(LEVEL, (0, 0, 0), (0.0, 0.0, -10.0), (0, 0, 0))  # 10 m up (NED down = -10)
    assert high.pressure_alt_m - low.pressure_alt_m == pytest.approx(10.0)
    assert (low.abs_pressure_hpa - high.abs_pressure_hpa) / 10.0 == pytest.approx(0.113, abs=0.01)
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)


def test_a_gps_fix_is_where_the_gcs_will_place_the_vehicle():
    # The GCS turns EKF origins back into metres with the same projection: round trip to a millimetre.
    fix = sensors().gps((12.5, -30.0, -2.0), (1.0, -0.5, 0.2))
    n, e, u = offset_neu_m(HOME, GeoPoint(fix.lat_deg, fix.lon_deg, fix.alt_m))
    assert (n, e, u) == pytest.approx((12.5, -30.0, 2.0), abs=1e-3)
    assert fix.v_NED_mps == pytest.approx((1.0, -0.5, 0.2), abs=1e-6)
    assert fix.fix_type == 3 and fix.satellites >= 6


def test_noise_repeats_with_its_seed_and_never_repeats_a_reading():
    state = (LEVEL, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    a, b, c = sensors(SensorNoise(), 7), sensors(SensorNoise(), 7), sensors(SensorNoise(), 8)
    ra = [a.imu(*state) for _ in range(200)]
    assert ra == [b.imu(*state) for _ in range(200)]
    assert ra != [c.imu(*state) for _ in range(200)]
    # PX4 drops a sensor whose value repeats exactly: none of ours does.
    assert len({r.mag_FRD_gauss for r in ra}) == 200 and len({r.accel_FRD_mps2 for r in ra}) == 200


def test_noise_scales_as_one():
    base, double = (
        SensorNoise(accel_bias_mps2=(0.1, 0.0, -0.1)),
        SensorNoise(accel_bias_mps2=(0.1, 0.0, -0.1)).scaled(2),
    )
    assert double.gps_m == 2 * base.gps_m and double.mocap_rad == 2 * base.mocap_rad
    assert double.accel_bias_mps2 == (0.2, 0.0, -0.2)
