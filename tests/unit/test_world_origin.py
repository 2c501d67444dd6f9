"""The world origin: geodetic offsets as PX4 maps GPS, the config key, GPS_GLOBAL_ORIGIN from the wire."""

import math
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.config import ConfigError, load_config
from gcs.core.geodesy import EARTH_RADIUS_M, GeoPoint, displaced, lla_problem, offset_neu_m
from tests.conftest import ROOT
from vehicle_bridge.decode import apply_message
from vehicle_bridge.link import VehicleTelemetry

HOME = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home
MISSION = (ROOT / "configs/emulator.toml").read_text()


def test_one_wire_step_of_latitude_is_1_1_cm_north():
    n, e, u = offset_neu_m(HOME, GeoPoint(HOME.lat_deg + 1e-7, HOME.lon_deg, HOME.alt_m + 2.5))
    assert n == pytest.approx(0.01112, abs=1e-5) and abs(e) < 1e-9 and u == pytest.approx(2.5)


def test_longitude_shrinks_with_the_cosine_of_latitude():
    _, e, _ = offset_neu_m(HOME, GeoPoint(HOME.lat_deg, HOME.lon_deg + 1e-4, HOME.alt_m))
    assert e == pytest.approx(math.radians(1e-4) * EARTH_RADIUS_M * math.cos(math.radians(HOME.lat_deg)), rel=1e-6)


def test_ten_metres_east_and_back():
    p = displaced(HOME, 0.0, 10.0, 0.0)
    assert p.lat_deg == pytest.approx(HOME.lat_deg, abs=1e-9) and p.lon_deg > HOME.lon_deg
    assert offset_neu_m(HOME, p) == pytest.approx((0.0, 10.0, 0.0), abs=1e-6)
    # Seen from there: the great circle east bends towards the pole, by d^2 tan(lat) / R (17 um).
    assert offset_neu_m(p, HOME) == pytest.approx((0.0, -10.0, 0.0), abs=1e-4)


@settings(max_examples=300, deadline=None)
@given(
    lat=st.floats(-85.0, 85.0),
    lon=st.floats(-180.0, 180.0),
    alt=st.floats(-100.0, 5000.0),
    north=st.floats(-2000.0, 2000.0),
    east=st.floats(-2000.0, 2000.0),
    up=st.floats(-100.0, 100.0),
)
def test_offset_inverts_displacement(lat, lon, alt, north, east, up):
    origin = GeoPoint(lat, lon, alt)
    got = offset_neu_m(origin, displaced(origin, north, east, up))
    assert got == pytest.approx((north, east, up), abs=1e-6)


@pytest.mark.parametrize(
    "lla, why",
    [
        ((91.0, 8.0, 400.0), "latitude 91 deg is outside [-90, 90]"),
        ((45.0, -180.5, 400.0), "longitude -180.5 deg is outside [-180, 180]"),
        ((45.0, 8.0, math.nan), "must be finite"),
        ((45.0, 8.0, 2e5), "altitude 200000 m is outside"),
        ((45.0, None, 400.0), "must be numbers"),
    ],
)
def test_unusable_points_say_why(lla, why):
    assert why in lla_problem(*lla)


def _config(tmp_path, links: str):
    p = tmp_path / "c.toml"
    p.write_text(MISSION.replace("[[runs]]", f"[links]\n{links}\n[[runs]]", 1))
    return load_config(p)


def test_world_origin_config(tmp_path):
    cfg = _config(tmp_path, "world_origin_lla = [47.397742, 8.545594, 488.0]")
    assert cfg.links.world_origin_lla == (47.397742, 8.545594, 488.0)
    assert load_config(ROOT / "configs/emulator.toml").emulator.home_lla == (47.397742, 8.545594, 488.0)


@pytest.mark.parametrize(
    "links, line",
    [
        ("world_origin_lla = [95.0, 8.5, 400.0]", "links.world_origin_lla: latitude 95 deg is outside [-90, 90]"),
        ("world_origin_lla = [45.0, 181.0, 400.0]", "links.world_origin_lla: longitude 181 deg is outside"),
        ("world_origin_lla = [45.0, 8.5, inf]", "links.world_origin_lla.2: Input should be a finite number"),
        ("world_origin_lla = [45.0, 8.5]", "links.world_origin_lla"),
        (
            "world_origin_lla = [45.0, 8.5, 400.0]\nvehicle_ground_z_m = 0.1",
            "links: world_origin_lla and vehicle_ground_z_m exclude each other",
        ),
    ],
)
def test_world_origin_refusals_are_one_line(tmp_path, links, line):
    with pytest.raises(ConfigError) as err:
        _config(tmp_path, links)
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'c.toml'}: {line}") and "\n" not in msg, msg


def _origin(lat, lon, alt) -> SimpleNamespace:
    return SimpleNamespace(latitude=lat, longitude=lon, altitude=alt, time_usec=0)


def test_gps_global_origin_decodes_to_degrees_and_metres():
    t = apply_message(VehicleTelemetry(1), "GPS_GLOBAL_ORIGIN", _origin(473977428, 85455954, 489423), 5.0)
    assert t.ekf_origin_lla == pytest.approx((47.3977428, 8.5455954, 489.423)) and t.ekf_origin_mono_s == 5.0


@pytest.mark.parametrize(
    "fields",
    [
        (900000001, 85455954, 489423),  # latitude beyond the pole
        (473977428, -1800000001, 489423),
        (473977428, 85455954, 2**31 - 1),  # 2147 km up
        (473977428, None, 489423),  # MAVSDK's JSON null
        (473977428, "8", 489423),
        (473977428, math.nan, 489423),
        (True, 85455954, 489423),
    ],
)
def test_hostile_gps_global_origin_is_dropped(fields):
    good = apply_message(VehicleTelemetry(1), "GPS_GLOBAL_ORIGIN", _origin(473977428, 85455954, 489423), 1.0)
    t = apply_message(good, "GPS_GLOBAL_ORIGIN", _origin(*fields), 2.0)
    assert t == good  # the last valid origin stays, nothing of the bad one is taken
