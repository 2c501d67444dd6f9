"""Preflight with GPS (fast, no PX4): the estimator's health from SYS_STATUS and ESTIMATOR_STATUS as
PX4 v1.16 reports them, and each vehicle's EKF origin placing its start in the world frame."""

import dataclasses

import pytest
from pymavlink.dialects.v20 import common as mavlink2

import gcs.flight.preflight as preflight_module
from gcs.core.geodesy import GeoPoint, displaced
from gcs.flight.origins import GPS_GLOBAL_ORIGIN
from gcs.flight.preflight import ESTIMATOR_STATUS
from tests.unit.test_px4_preflight import PX4_HEALTH, FakeLink, preflight
from vehicle_bridge.decode import apply_message
from vehicle_bridge.link import CommandError

XY = mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
HOME = GeoPoint(47.397742, 8.545594, 488.0)
FENCE = ((-5.0, 5.0), (-1.5, 8.0))


class GpsLink(FakeLink):
    """A PX4-like link with GPS: ESTIMATOR_STATUS flags, and an EKF origin that PX4 DENIES requests
    for until it has one, then sends on request (``denials`` refusals first; None: never)."""

    def __init__(self, sysid, *, flags=0x3FF, origin=HOME, denials=1, **kw):
        super().__init__(sysid, **kw)
        self.origin, self.denials, self.requests = origin, denials, 0
        est = mavlink2.MAVLink_estimator_status_message(0, flags, 0, 0, 0, 0, 0, 0, 0, 0)
        self.tel = apply_message(self.tel, "ESTIMATOR_STATUS", est, 0.0)

    async def request_message(self, message_id):
        assert message_id == GPS_GLOBAL_ORIGIN
        self.requests += 1
        if self.denials is None or self.requests <= self.denials:
            raise CommandError(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_RESULT_DENIED)
        o = self.origin
        msg = mavlink2.MAVLink_gps_global_origin_message(
            round(o.lat_deg * 1e7), round(o.lon_deg * 1e7), round(o.alt_m * 1e3), 0
        )
        self.tel = apply_message(self.tel, "GPS_GLOBAL_ORIGIN", msg, 0.0)


@pytest.fixture(autouse=True)
def short_waits(monkeypatch):
    monkeypatch.setattr(preflight_module, "HEALTH_SETTLE_S", 0.3)
    monkeypatch.setattr(preflight_module, "ORIGIN_TIMEOUT_S", 1.2)


def test_a_converged_team_passes_and_estimator_status_is_requested():
    links = [GpsLink(i) for i in (1, 2, 3, 4)]
    assert preflight(links, world_origin_lla=(HOME.lat_deg, HOME.lon_deg, HOME.alt_m), geofence=FENCE) == []
    assert all((ESTIMATOR_STATUS, 0.5) in lk.intervals and lk.requests == 2 for lk in links)


def test_xy_position_not_yet_valid_is_an_unhealthy_estimator():
    """PX4 v1.16 before EKF2 has a position: SYS_STATUS XY_POSITION_CONTROL present, enabled, not healthy."""
    links = [GpsLink(1, health=PX4_HEALTH & ~XY)] + [GpsLink(i) for i in (2, 3, 4)]
    (problem,) = preflight(links)
    assert problem == "sysid 1: estimator not healthy: XY_POSITION_CONTROL (SYS_STATUS)"


@pytest.mark.parametrize(
    "flags, text",
    [
        (0xE5, "ESTIMATOR_STATUS lacks VELOCITY_HORIZ, POS_HORIZ_REL, POS_HORIZ_ABS"),  # measured 2.8 s after boot
        (0x400, "ESTIMATOR_STATUS lacks ATTITUDE, VELOCITY_HORIZ"),  # measured at boot: a GPS glitch, no solution
        (0x3FF | mavlink2.ESTIMATOR_GPS_GLITCH, "ESTIMATOR_STATUS reports GPS_GLITCH"),
    ],
)
def test_estimator_status_flags_name_what_is_missing(flags, text):
    links = [GpsLink(2, flags=flags)] + [GpsLink(i) for i in (1, 3, 4)]
    (problem,) = preflight(links, world_origin_lla=(HOME.lat_deg, HOME.lon_deg, HOME.alt_m))
    assert problem.startswith("sysid 2: estimator not healthy: ") and text in problem, problem


def test_on_motion_capture_a_relative_position_is_enough():
    """EKF2 on external vision has no absolute horizontal position; with no world origin to place the
    vehicles by GPS it is not asked for, but a missing relative one still fails."""
    vision = 0x3FF & ~mavlink2.ESTIMATOR_POS_HORIZ_ABS
    assert preflight([GpsLink(i, flags=vision) for i in (1, 2, 3, 4)]) == []
    links = [GpsLink(1, flags=vision & ~mavlink2.ESTIMATOR_POS_HORIZ_REL)] + [GpsLink(i) for i in (2, 3, 4)]
    (problem,) = preflight(links)
    assert problem == "sysid 1: estimator not healthy: ESTIMATOR_STATUS lacks POS_HORIZ_REL"


def test_no_ekf_origin_is_one_line_naming_the_sysid():
    links = [GpsLink(1), GpsLink(2), GpsLink(3, denials=None), GpsLink(4)]
    problems = preflight(links, world_origin_lla=(HOME.lat_deg, HOME.lon_deg, HOME.alt_m))
    assert problems == ["sysid 3: no EKF origin (GPS_GLOBAL_ORIGIN): its estimator has no global position"]
    assert links[2].requests >= 2  # asked again after the refusal


def test_the_world_origin_places_each_start_in_the_fence():
    """World origin 10 m east of a vehicle's EKF origin: that vehicle stands at y = -10 m, outside."""
    world = displaced(HOME, 0.0, 10.0, 0.0)
    links = [GpsLink(1, origin=HOME)] + [GpsLink(i, origin=world) for i in (2, 3, 4)]
    (problem,) = preflight(links, world_origin_lla=dataclasses.astuple(world), geofence=FENCE)
    assert problem.startswith("sysid 1 stands at y = -10.00 m, z = 0.30 m, outside the geofence"), problem


def test_ekf_origins_are_not_asked_for_without_a_world_origin():
    links = [GpsLink(i) for i in (1, 2, 3, 4)]
    assert preflight(links) == [] and all(lk.requests == 0 for lk in links)
