"""Each vehicle's EKF origin (GPS_GLOBAL_ORIGIN) and its offset from the world origin.

With GPS, PX4's EKF2 puts its local origin at its first fix, so each vehicle's LOCAL_POSITION_NED is
relative to where it started, not to the box's world frame. Measured on PX4 v1.16 SITL (SIH): it
sends GPS_GLOBAL_ORIGIN once when its EKF sets the origin (about 1 s after boot), before a GCS may
listen; MAV_CMD_REQUEST_MESSAGE 49 is DENIED (MAV_RESULT 2) until then, and afterwards ACCEPTED with
the same origin sent again. So the origin is requested, a few times, until one arrives.
"""

from __future__ import annotations

import asyncio
import time

from gcs.core.geodesy import GeoPoint, offset_neu_m
from vehicle_bridge.link import CommandError, VehicleLink

GPS_GLOBAL_ORIGIN = 49  # MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
REQUEST_PERIOD_S = 0.5  # between requests: PX4 answers within a few ms of its ACK


async def wait_origin(link: VehicleLink, timeout_s: float) -> bool:
    """Request the vehicle's EKF origin every ``REQUEST_PERIOD_S`` until one arrived (True) or
    ``timeout_s`` passed (False). A refusal (no origin yet) or a lost request is retried."""
    end = time.monotonic() + timeout_s
    while link.telemetry().ekf_origin_lla is None:
        if time.monotonic() > end:
            return False
        try:
            await asyncio.wait_for(link.request_message(GPS_GLOBAL_ORIGIN), max(0.05, end - time.monotonic()))
        except (CommandError, asyncio.TimeoutError):
            pass  # DENIED before the EKF has an origin; no answer: the next try
        deadline = min(end, time.monotonic() + REQUEST_PERIOD_S)
        while link.telemetry().ekf_origin_lla is None and time.monotonic() < deadline:
            await asyncio.sleep(0.02)
    return True


def no_origin_line(sysid: int) -> str:
    return f"sysid {sysid}: no EKF origin (GPS_GLOBAL_ORIGIN): its estimator has no global position"


def origin_offsets_neu_m(
    links: list[VehicleLink], world: tuple[float, float, float]
) -> list[tuple[float, float, float] | None]:
    """Each vehicle's EKF origin relative to the world origin ``world`` (lat deg, lon deg, alt m):
    (north, east, up) in metres, None for a vehicle whose origin has not arrived."""
    w = GeoPoint(*world)
    out: list[tuple[float, float, float] | None] = []
    for link in links:
        lla = link.telemetry().ekf_origin_lla
        out.append(None if lla is None else offset_neu_m(w, GeoPoint(*lla)))
    return out
