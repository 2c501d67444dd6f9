"""Preflight: every expected vehicle answers, is healthy and on the ground, the box pose is fresh.

Runs once before anything is streamed; returns the problems found (empty: go). It also sets what
the mission relies on: telemetry at the control rate and PX4's offboard-loss action.

Against PX4 as it is (v1.16, measured on SITL): it refuses SET_MESSAGE_INTERVAL for HEARTBEAT
(MAV_RESULT_FAILED), so the mode comes from CURRENT_MODE (436), requested at the same 10 Hz (PX4 sends it
at 2 Hz and at once on a change); a vehicle that refuses that too is seen at the heartbeat's 1 Hz (logged
once, not a problem); its SYS_STATUS
reports the RC receiver enabled but not present and not healthy without RC, so health is judged on
present & enabled sensors only; it never signs, so with a signing key it is reported as unsigned,
not as silent. Each vehicle's measured start position must lie inside the geofence (the fence is
applied to measured positions in flight; SIH's EKF ground is 0.2-0.55 m below z = 0: configs/px4_sitl.toml).

Estimator health, measured on PX4 v1.16 SITL (SIH, GPS): its first SYS_STATUS has nothing present
(not judged); until EKF2 has a position, SYS_STATUS reports XY_POSITION_CONTROL (0x4000) present and
enabled but not healthy (about 2 s after boot); then every present and enabled bit is healthy.
ESTIMATOR_STATUS (230) is not streamed on the API link by default but on request (SET_MESSAGE_INTERVAL
and REQUEST_MESSAGE both ACCEPTED); its flags go 0x400 (GPS_GLITCH, before GPS is fused), 0x24, 0xa4,
0xe5, then 0x3ff (attitude, velocities, positions relative and absolute, heights, predictions, and
CONST_POS_MODE: at rest) about 3 s after boot, and stay there. So both are judged
(vehicle_bridge.decode.estimator_problem): a vehicle whose SYS_STATUS estimator bits are unhealthy or
whose ESTIMATOR_STATUS lacks a position fails, after the settle time, with "estimator not healthy".

With a world origin ([links] world_origin_lla) each vehicle's EKF origin is requested
(gcs.flight.origins) and the start positions checked against the geofence are in the world frame.
"""

from __future__ import annotations

import asyncio
import logging
import time

from pymavlink.dialects.v20 import common as mavlink2

from gcs.flight.box_source import MocapBoxSource
from gcs.flight.origins import no_origin_line, origin_offsets_neu_m, wait_origin
from vehicle_bridge.decode import ESTIMATOR_SENSORS, estimator_problem, sensor_names
from vehicle_bridge.link import CommandError, VehicleLink

log = logging.getLogger("catenary.preflight")

HEARTBEAT, LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ATTITUDE_QUATERNION, SYS_STATUS = mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink2.MAVLINK_MSG_ID_SYS_STATUS
CURRENT_MODE = 436  # MAVLINK_MSG_ID_CURRENT_MODE, in MAVLink's development dialect (not in common)
ESTIMATOR_STATUS = mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS
ESTIMATOR_PERIOD_S = 0.5
MODE_PERIOD_S = 0.1  # the mode at 10 Hz: a vehicle leaving OFFBOARD is noticed within 0.1 s
# PX4 COM_OBL_RC_ACT: what a vehicle does when our setpoints stop (4 Land, 5 Hold).
OFFBOARD_LOSS_ACTIONS = {"land": 4, "hold": 5}


HEALTH_SETTLE_S = 5.0  # how long an unhealthy vehicle may take to report healthy before it is refused
ORIGIN_TIMEOUT_S = 3.0  # after the settle time: how long a vehicle's EKF origin may take to arrive


async def _wait(predicate, timeout_s: float, poll_s: float = 0.05) -> bool:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        await asyncio.sleep(poll_s)
    return True


def _unsigned(link: VehicleLink) -> int:
    return getattr(link.health(), "unsigned_rejected", 0)


# A vehicle heard unsigned for this long without one signed heartbeat does not sign. Not at once:
# anyone can send an unsigned frame with its sysid, while a signing vehicle's own 1 Hz heartbeat
# comes within this.
UNSIGNED_GRACE_S = 2.0


async def _heard(link: VehicleLink, timeout_s: float, poll_s: float = 0.05) -> bool:
    """The first heartbeat within ``timeout_s``; False early once the vehicle is heard only unsigned
    for ``UNSIGNED_GRACE_S``."""
    heartbeat = asyncio.ensure_future(link.wait_heartbeat(timeout_s))
    first_unsigned: float | None = None
    try:
        while not heartbeat.done():
            if _unsigned(link):
                first_unsigned = first_unsigned or time.monotonic()
                if time.monotonic() - first_unsigned > UNSIGNED_GRACE_S:
                    return False
            await asyncio.wait({heartbeat}, timeout=poll_s)
        return heartbeat.result()
    finally:
        heartbeat.cancel()


def unsigned_line(sysids: list[int]) -> str:
    ids = ", ".join(map(str, sysids))
    verb = "sends" if len(sysids) == 1 else "send"
    return f"sysid {ids} {verb} unsigned MAVLink: PX4 v1.16 does not sign; remove signing_key_hex"


def outside(p_m: tuple[float, float], fence: tuple[tuple[float, float], tuple[float, float]]) -> bool:
    (y0, y1), (z0, z1) = fence
    return not (y0 <= p_m[0] <= y1 and z0 <= p_m[1] <= z1)


async def run_preflight(
    links: list[VehicleLink],
    box: MocapBoxSource,
    *,
    period_s: float,
    connect_timeout_s: float,
    stale_s: float,
    min_battery_pct: float,
    offboard_loss_action: str | None,
    offboard_loss_timeout_s: float = 1.0,
    geofence: tuple[tuple[float, float], tuple[float, float]] | None = None,
    world_origin_lla: tuple[float, float, float] | None = None,
) -> list[str]:
    """All checks; ``offboard_loss_action`` None leaves the vehicles' parameters alone (dry run);
    ``geofence`` ((y0, y1), (z0, z1)), world plane, z up: every vehicle must start inside it;
    ``world_origin_lla`` (lat deg, lon deg, alt m): every vehicle must report its EKF origin, and
    its start is placed in the world frame by that origin's offset."""
    problems: list[str] = []
    answered = await asyncio.gather(*(_heard(link, connect_timeout_s) for link in links))
    unsigned = [link.sysid for link, ok in zip(links, answered) if not ok and _unsigned(link)]
    missing = [link.sysid for link, ok in zip(links, answered) if not ok and not _unsigned(link)]
    # Heard but every frame refused (signed with another key, or garbage): not the same as silence.
    refused = [link for link in links if link.sysid in missing and link.health().malformed]
    missing = [s for s in missing if s not in {link.sysid for link in refused}]
    if unsigned or missing or refused:
        return (
            ([unsigned_line(unsigned)] if unsigned else [])
            + [
                f"sysid {link.sysid}: {link.health().malformed} frames arrive but fail the signature or format "
                "check (a different signing_key_hex?)"
                for link in refused
            ]
            + (
                [f"no heartbeat from sysid {', '.join(map(str, missing))} within {connect_timeout_s:g} s"]
                if missing
                else []
            )
        )
    for link in links:
        if link.health().duplicate_sysid:
            problems.append(f"sysid {link.sysid}: two vehicles answer with this sysid")

    async def refusable_interval(
        link: VehicleLink, msg_id: int, refused: list[tuple[int, int]], period_s: float = MODE_PERIOD_S
    ) -> None:
        """Ask for ``msg_id`` every ``period_s``; a refusal is noted in ``refused``, no answer raises."""
        try:
            await link.set_message_interval(msg_id, period_s)
        except CommandError as exc:
            if exc.result is None:
                raise
            refused.append((link.sysid, exc.result))

    heartbeat_refused: list[tuple[int, int]] = []
    current_mode_refused: list[tuple[int, int]] = []
    estimator_refused: list[tuple[int, int]] = []

    async def configure(link: VehicleLink) -> None:
        # Vehicle state at the control rate: PX4's default 30 Hz position would be up to 33 ms old.
        for msg_id in (LOCAL_POSITION_NED, ATTITUDE_QUATERNION):
            await link.set_message_interval(msg_id, period_s)
        await link.set_message_interval(SYS_STATUS, 0.5)
        # The mode travels only in HEARTBEAT: at PX4's 1 Hz a vehicle switched out of OFFBOARD would go
        # unnoticed for up to a second while the team flies on without it. PX4 always refuses this one
        # (MAV_RESULT_FAILED): expected, the mode is then seen at 1 Hz. No answer at all stays a problem.
        await refusable_interval(link, HEARTBEAT, heartbeat_refused)
        # So the mode comes from CURRENT_MODE, which PX4 streams on request; refused, it stays at 1 Hz.
        await refusable_interval(link, CURRENT_MODE, current_mode_refused)
        # The EKF's own flags (PX4 streams them on request only); refused, SYS_STATUS alone judges it.
        await refusable_interval(link, ESTIMATOR_STATUS, estimator_refused, ESTIMATOR_PERIOD_S)
        if offboard_loss_action is not None:
            await link.set_param("COM_OBL_RC_ACT", OFFBOARD_LOSS_ACTIONS[offboard_loss_action], integer=True)
            await link.set_param("COM_OF_LOSS_T", offboard_loss_timeout_s)

    for link, outcome in zip(links, await asyncio.gather(*(configure(lk) for lk in links), return_exceptions=True)):
        if isinstance(outcome, Exception):
            problems.append(f"sysid {link.sysid}: {outcome}")
    if heartbeat_refused:
        log.info(
            "sysid %s refused a 10 Hz HEARTBEAT (MAV_RESULT %s; PX4 always does): heartbeats stay at 1 Hz, "
            "modes come from CURRENT_MODE",
            ", ".join(str(i) for i, _ in sorted(heartbeat_refused)),
            ", ".join(sorted({str(r) for _, r in heartbeat_refused})),
        )
    if current_mode_refused:
        log.info(
            "sysid %s refused a 10 Hz CURRENT_MODE (MAV_RESULT %s): modes are seen at the heartbeat's 1 Hz",
            ", ".join(str(i) for i, _ in sorted(current_mode_refused)),
            ", ".join(sorted({str(r) for _, r in current_mode_refused})),
        )

    if estimator_refused:
        log.info(
            "sysid %s refused ESTIMATOR_STATUS (MAV_RESULT %s): the estimator is judged on SYS_STATUS alone",
            ", ".join(str(i) for i, _ in sorted(estimator_refused)),
            ", ".join(sorted({str(r) for _, r in estimator_refused})),
        )

    def reported() -> bool:
        return all(lk.telemetry().sensors_healthy is not None and lk.telemetry().p_NED_m is not None for lk in links)

    if not await _wait(reported, 3.0):
        problems.append(
            "no SYS_STATUS or position from sysid "
            + ", ".join(
                str(lk.sysid)
                for lk in links
                if lk.telemetry().sensors_healthy is None or lk.telemetry().p_NED_m is None
            )
        )

    # A vehicle just booted may still be settling (PX4 SITL: XY position control unhealthy for a
    # moment after "Ready for takeoff!"): give its health a few SYS_STATUS periods before judging.
    absolute = world_origin_lla is not None  # GPS placement needs each EKF's absolute position

    def healthy(t) -> bool:
        return t.sensors_healthy is not False and estimator_problem(t, absolute) is None

    await _wait(lambda: all(healthy(lk.telemetry()) for lk in links), HEALTH_SETTLE_S)
    offsets: list[tuple[float, float, float] | None] = [(0.0, 0.0, 0.0)] * len(links)
    if world_origin_lla is not None:
        arrived = await asyncio.gather(*(wait_origin(link, ORIGIN_TIMEOUT_S) for link in links))
        problems += [no_origin_line(link.sysid) for link, ok in zip(links, arrived) if not ok]
        offsets = origin_offsets_neu_m(links, world_origin_lla)
    for link, offset in zip(links, offsets):
        t = link.telemetry()
        if (estimator := estimator_problem(t, absolute)) is not None:
            problems.append(f"sysid {link.sysid}: estimator not healthy: {estimator}")
        if other := t.sensors_unhealthy & ~ESTIMATOR_SENSORS:
            problems.append(f"sysid {link.sysid}: sensors unhealthy (SYS_STATUS: {sensor_names(other)})")
        if geofence is not None and t.p_NED_m is not None and offset is not None:
            _, east, down = t.p_NED_m
            y, z = east + offset[1], -down + offset[2]  # the world frame: the EKF origin's offset added
            if outside((y, z), geofence):
                (y0, y1), (z0, z1) = geofence
                problems.append(
                    f"sysid {link.sysid} stands at y = {y:.2f} m, z = {z:.2f} m, outside the geofence "
                    f"y [{y0:g}, {y1:g}], z [{z0:g}, {z1:g}] m ([limits]; SIH's EKF ground is up to 0.55 m off z = 0)"
                )
        if t.battery_remaining_pct is not None and 0 <= t.battery_remaining_pct < min_battery_pct:
            problems.append(f"sysid {link.sysid}: battery {t.battery_remaining_pct} % < {min_battery_pct:g} %")
        if t.armed or t.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR:
            problems.append(
                f"sysid {link.sysid}: already {'armed' if t.armed else 'in the air'}; the mission starts on the ground"
            )
    if not await _wait(lambda: box.state is not None and box.age_s() <= stale_s, 2.0):
        problems.append(
            "no fresh box pose"
            + (f" (last one {box.age_s():.2f} s old)" if box.state is not None else " (none received)")
        )
    for p in problems:
        log.warning("preflight: %s", p)
    return problems
