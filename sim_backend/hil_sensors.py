"""What a vehicle's sensors read, from the plant's truth: the fields of MAVLink's HIL_SENSOR and HIL_GPS.

Pure (math and numpy's seeded generator; no I/O). Frames: the vehicle's attitude ``q_NB`` (w, x, y, z)
turns body FRD into NED; positions, velocities and accelerations come in NED about the home point.

- Accelerometer: specific force in FRD, f = R_NB^T (a - g) with g = (0, 0, +g) in NED: a vehicle at
  rest reads (0, 0, -g).
- Gyroscope: body rates in FRD.
- Magnetometer: the home's field (strength, inclination, declination: the world magnetic model's
  values there, which PX4 checks the reading against) in FRD, gauss.
- Barometer: the ISA pressure at the vehicle's altitude above mean sea level, hPa; temperature ISA.
- GPS: latitude and longitude of the NED offset from home (PX4's own projection, gcs.core.geodesy),
  altitude, NED velocity, a 3-D fix with 10 satellites, HDOP/VDOP as eph/epv.

Noise. PX4 takes a sensor whose value repeats exactly for about 100 samples as stale and stops using
it (measured: a noise-free magnetometer left EKF2 without heading, "Arming denied: resolve system
health failures"); so every channel gets white Gaussian noise (and an optional constant bias), from
a generator seeded per vehicle: the same seed, the same readings.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gcs.core.geodesy import GeoPoint, displaced

# HIL_SENSOR.fields_updated bits (MAVLink HIL_SENSOR_UPDATED_FLAGS)
ACCEL_GYRO_BITS = 0x3F
MAG_BITS = 0x1C0
BARO_BITS = 0x200 | 0x800 | 0x1000  # absolute pressure, pressure altitude, temperature


@dataclass(frozen=True)
class MagneticField:
    strength_gauss: float
    inclination_deg: float  # positive down
    declination_deg: float  # positive east of true north

    def ned_gauss(self) -> tuple[float, float, float]:
        inc, dec = math.radians(self.inclination_deg), math.radians(self.declination_deg)
        horizontal = self.strength_gauss * math.cos(inc)
        return horizontal * math.cos(dec), horizontal * math.sin(dec), self.strength_gauss * math.sin(inc)


@dataclass(frozen=True)
class SensorNoise:
    """One standard deviation of white noise per reading (and constant biases), in the units below."""

    accel_mps2: float = 0.02
    gyro_radps: float = 0.002
    mag_gauss: float = 0.001
    baro_hpa: float = 0.002  # about 1.7 cm of altitude
    gps_m: float = 0.005
    gps_mps: float = 0.01
    mocap_m: float = 0.0005  # a motion-capture system's pose: half a millimetre
    mocap_rad: float = 0.001
    accel_bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def scaled(self, k: float) -> SensorNoise:
        """Every standard deviation and bias times ``k``."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = tuple(k * x for x in v) if isinstance(v, tuple) else k * v
        return SensorNoise(**out)


@dataclass(frozen=True)
class ImuReading:
    """HIL_SENSOR's fields (FRD; gauss; hPa; m; deg C)."""

    accel_FRD_mps2: tuple[float, float, float]
    gyro_FRD_radps: tuple[float, float, float]
    mag_FRD_gauss: tuple[float, float, float]
    abs_pressure_hpa: float
    pressure_alt_m: float
    temperature_degc: float


@dataclass(frozen=True)
class GpsReading:
    """HIL_GPS's fields in their units: degrees, metres AMSL, m/s NED."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    v_NED_mps: tuple[float, float, float]
    eph_m: float
    epv_m: float
    satellites: int = 10
    fix_type: int = 3


def rotation_NB(q_NB: tuple[float, float, float, float]) -> np.ndarray:
    """The rotation matrix of a unit quaternion (w, x, y, z): body vectors to NED."""
    w, x, y, z = q_NB
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """International Standard Atmosphere pressure (hPa) at an altitude (m) in the troposphere."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


def isa_temperature_degc(alt_amsl_m: float) -> float:
    return 15.0 - 0.0065 * alt_amsl_m


class VehicleSensors:
    """One vehicle's sensors; ``seed`` makes its noise repeatable."""

    def __init__(
        self,
        home: GeoPoint,
        field: MagneticField,
        noise: SensorNoise,
        gravity_mps2: float,
        seed: int,
        eph_m: float = 0.3,
    ):
        self.home, self.noise, self.g, self.eph_m = home, noise, gravity_mps2, eph_m
        self.field_NED = np.array(field.ned_gauss())
        self._rng = np.random.default_rng(seed)

    def _noisy(self, values, sd: float, bias=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
        out = np.asarray(values, dtype=float) + np.asarray(bias) + sd * self._rng.standard_normal(3)
        return float(out[0]), float(out[1]), float(out[2])

    def imu(
        self,
        q_NB: tuple[float, float, float, float],
        omega_FRD_radps: tuple[float, float, float],
        p_NED_m: tuple[float, float, float],
        a_NED_mps2: tuple[float, float, float],
    ) -> ImuReading:
        """Every HIL_SENSOR field from the vehicle's attitude, rates, position and acceleration."""
        n = self.noise
        R_T = rotation_NB(q_NB).T
        specific = R_T @ (np.asarray(a_NED_mps2) - np.array([0.0, 0.0, self.g]))
        alt = self.home.alt_m - p_NED_m[2]
        baro_sd = n.baro_hpa * float(self._rng.standard_normal())
        return ImuReading(
            self._noisy(specific, n.accel_mps2, n.accel_bias_mps2),
            self._noisy(omega_FRD_radps, n.gyro_radps, n.gyro_bias_radps),
            self._noisy(R_T @ self.field_NED, n.mag_gauss),
            isa_pressure_hpa(alt) + baro_sd,
            alt,
            isa_temperature_degc(alt),
        )

    def mocap(
        self, p_NED_m: tuple[float, float, float], v_NED_mps: tuple[float, float, float], q_NB
    ) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float, float]]:
        """The vehicle's pose as a mocap system measures it (NED about home, FRD to NED), and its velocity."""
        n = self.noise
        dx, dy, dz = (0.5 * n.mocap_rad * g for g in self._rng.standard_normal(3))
        w, x, y, z = q_NB  # q * (1, dx, dy, dz): a small rotation about body axes, renormalized
        q = (
            w - x * dx - y * dy - z * dz,
            w * dx + x + y * dz - z * dy,
            w * dy - x * dz + y + z * dx,
            w * dz + x * dy - y * dx + z,
        )
        norm = sum(c * c for c in q) ** 0.5
        return self._noisy(p_NED_m, n.mocap_m), self._noisy(v_NED_mps, n.gps_mps), tuple(c / norm for c in q)

    def gps(self, p_NED_m: tuple[float, float, float], v_NED_mps: tuple[float, float, float]) -> GpsReading:
        n = self.noise
        pn, pe, pd = self._noisy(p_NED_m, n.gps_m)
        fix = displaced(self.home, pn, pe, -pd)
        return GpsReading(
            fix.lat_deg,
            fix.lon_deg,
            fix.alt_m,
            self._noisy(v_NED_mps, n.gps_mps),
            eph_m=self.eph_m,
            epv_m=1.5 * self.eph_m,
        )
