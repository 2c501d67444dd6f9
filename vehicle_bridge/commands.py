"""The ``VehicleLink`` verbs that are one COMMAND_LONG each, on top of a link's ``command()``, and
the wait for the first heartbeat (both links set their ``_heartbeat`` event on one)."""

from __future__ import annotations

import asyncio
import logging
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.px4_modes import PX4_FORCE_DISARM_MAGIC, Px4Mode
from vehicle_bridge.link import CommandError

# Shared by both links: the component commands and setpoints go to, and SET_ATTITUDE_TARGET's
# type_mask (attitude and thrust flown, body rates ignored).
AUTOPILOT = mavlink2.MAV_COMP_ID_AUTOPILOT1
RATES_IGNORED = (
    mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)

# PX4 refuses ARM as TEMPORARILY_REJECTED while one of its health checks fails for a moment (seen with
# PX4 in the loop: "Arming denied: Resolve system health failures first" from one vehicle of four, a
# second after its "Ready for takeoff!"; EKF2's "horizontal position unstable" had come and gone). It
# means: ask again. Four tries half a second apart, then the refusal stands. PX4 in OFFBOARD attitude
# accepts ARM without a position, and its XY position went unhealthy for 2 s just after such a refusal
# (PX4 in the loop): a retry waits up to ARM_SETTLE_S for the caller's ``ready`` (the estimator's
# position back) first, or the team flies on a vehicle the position-loss failsafe drops at once.
ARM_TRIES, ARM_RETRY_S, ARM_SETTLE_S = 4, 0.5, 5.0

log = logging.getLogger("catenary.link")


class CommandVerbs:
    """Mixin over the link's ``command()`` (which returns the MAV_RESULT): arm, disarm, set_mode, land,
    set_message_interval, request_message, each raising CommandError unless accepted."""

    _heartbeat: asyncio.Event

    async def wait_heartbeat(self, timeout_s: float) -> bool:
        try:
            await asyncio.wait_for(self._heartbeat.wait(), timeout_s)
            return True
        except asyncio.TimeoutError:
            return False

    async def _accepted(self, command: int, *params: float) -> None:
        result = await self.command(command, *params)
        if result != mavlink2.MAV_RESULT_ACCEPTED:
            raise CommandError(command, result)

    async def arm(
        self,
        tries: int = ARM_TRIES,
        wait_s: float = ARM_RETRY_S,
        ready: Callable[[], bool] | None = None,
        settle_s: float = ARM_SETTLE_S,
    ) -> None:
        """Arm; a TEMPORARILY_REJECTED answer is asked again ``tries`` times in all, ``wait_s`` apart,
        each time once ``ready()`` holds (polled every 0.1 s for up to ``settle_s``; then the refusal
        stands)."""
        for k in range(tries):
            try:
                await self._accepted(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                return
            except CommandError as exc:
                if exc.result != mavlink2.MAV_RESULT_TEMPORARILY_REJECTED or k == tries - 1:
                    raise
                refusal = exc
            await asyncio.sleep(wait_s)
            if ready is not None:
                if not ready():
                    log.info("ARM refused for now; asking again once the estimator has its position back")
                for _ in range(round(settle_s / 0.1)):
                    if ready():
                        break
                    await asyncio.sleep(0.1)
                else:
                    raise refusal

    async def disarm(self, force: bool = False) -> None:
        await self._accepted(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, PX4_FORCE_DISARM_MAGIC if force else 0)

    async def set_mode(self, name: str) -> None:
        """PX4's mode by name (a ``Px4Mode`` member's: "OFFBOARD", "HOLD", "LAND", ...)."""
        mode = Px4Mode[name]
        custom = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # base mode: "the mode is in param2, param3"
        await self._accepted(mavlink2.MAV_CMD_DO_SET_MODE, custom, mode.main, mode.sub)

    async def land(self) -> None:
        await self._accepted(mavlink2.MAV_CMD_NAV_LAND)  # PX4 descends and disarms on its own

    async def set_message_interval(self, message_id: int, interval_s: float) -> None:
        await self._accepted(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 * interval_s)

    async def request_message(self, message_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE: the vehicle sends message ``message_id`` once (if it accepts)."""
        await self._accepted(mavlink2.MAV_CMD_REQUEST_MESSAGE, message_id)
