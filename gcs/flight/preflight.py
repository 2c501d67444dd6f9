"""Preflight: every expected vehicle answers, is healthy and on the ground, the box pose is fresh.

Runs once before anything is streamed; returns the problems found (empty: go). It also sets what
the mission relies on: telemetry at the control rate and PX4's offboard-loss action.
"""

from __future__ import annotations

import asyncio
import logging
import time

from pymavlink.dialects.v20 import common as mavlink2

from gcs.flight.box_source import MocapBoxSource
from vehicle_bridge.link import VehicleLink

log = logging.getLogger("catenary.preflight")

HEARTBEAT, LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ATTITUDE_QUATERNION, SYS_STATUS = mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink2.MAVLINK_MSG_ID_SYS_STATUS
# PX4 COM_OBL_RC_ACT: what a vehicle does when our setpoints stop (4 Land, 5 Hold).
OFFBOARD_LOSS_ACTIONS = {"land": 4, "hold": 5}


async def _wait(predicate, timeout_s: float, poll_s: float = 0.05) -> bool:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        await asyncio.sleep(poll_s)
    return True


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
) -> list[str]:
    """All checks; ``offboard_loss_action`` None leaves the vehicles' parameters alone (dry run)."""
    problems: list[str] = []
    answered = await asyncio.gather(*(link.wait_heartbeat(connect_timeout_s) for link in links))
    missing = [link.sysid for link, ok in zip(links, answered) if not ok]
    if missing:
        return [f"no heartbeat from sysid {', '.join(map(str, missing))} within {connect_timeout_s:g} s"]
    for link in links:
        if link.health().duplicate_sysid:
            problems.append(f"sysid {link.sysid}: two vehicles answer with this sysid")

    async def configure(link: VehicleLink) -> None:
        # Vehicle state at the control rate: PX4's default 30 Hz position would be up to 33 ms old.
        for msg_id in (LOCAL_POSITION_NED, ATTITUDE_QUATERNION):
            await link.set_message_interval(msg_id, period_s)
        await link.set_message_interval(SYS_STATUS, 0.5)
        # The mode travels only in HEARTBEAT: at PX4's 1 Hz a vehicle switched out of OFFBOARD would go
        # unnoticed for up to a second while the team flies on without it.
        await link.set_message_interval(HEARTBEAT, 0.1)
        if offboard_loss_action is not None:
            await link.set_param("COM_OBL_RC_ACT", OFFBOARD_LOSS_ACTIONS[offboard_loss_action], integer=True)
            await link.set_param("COM_OF_LOSS_T", offboard_loss_timeout_s)

    for link, outcome in zip(links, await asyncio.gather(*(configure(lk) for lk in links), return_exceptions=True)):
        if isinstance(outcome, Exception):
            problems.append(f"sysid {link.sysid}: {outcome}")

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
    for link in links:
        t = link.telemetry()
        if t.sensors_healthy is False:
            problems.append(f"sysid {link.sysid}: sensors or estimator unhealthy (SYS_STATUS)")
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
