"""The vehicle-link interface and the typed values it produces.

Units and frames are in the names: NED world, FRD body, as PX4 reports them. Times named ``_mono_s``
are this process's monotonic clock when the message arrived; ``time_boot_ms`` is the vehicle's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from gcs.core.px4_modes import mode_name


@dataclass(frozen=True)
class VehicleTelemetry:
    """The latest of everything a vehicle reported (None where nothing arrived yet)."""

    sysid: int
    heartbeat_mono_s: float | None = None
    armed: bool = False
    custom_mode: int = 0  # the mode flown, from the latest HEARTBEAT or CURRENT_MODE
    mode_mono_s: float | None = None  # when that one arrived
    system_status: int = 0
    landed_state: int = 0
    position_mono_s: float | None = None
    time_boot_ms: int = 0
    p_NED_m: tuple[float, float, float] | None = None
    v_NED_mps: tuple[float, float, float] | None = None
    attitude_mono_s: float | None = None
    q_NED_FRD: tuple[float, float, float, float] | None = None
    rates_FRD_radps: tuple[float, float, float] | None = None
    battery_V: float | None = None
    battery_remaining_pct: int | None = None
    sensors_healthy: bool | None = None  # every present and enabled SYS_STATUS sensor healthy
    sensors_unhealthy: int = 0  # SYS_STATUS bits present and enabled but not healthy
    estimator_flags: int | None = None  # ESTIMATOR_STATUS flags (ESTIMATOR_STATUS_FLAGS bits)
    # The EKF's local origin (GPS_GLOBAL_ORIGIN): (lat deg, lon deg, alt m AMSL), and when it arrived.
    ekf_origin_lla: tuple[float, float, float] | None = None
    ekf_origin_mono_s: float | None = None

    @property
    def mode(self) -> str:
        """PX4's mode by name ("OFFBOARD", "HOLD", "LAND", ...; see gcs.core.px4_modes)."""
        return mode_name(self.custom_mode)


@dataclass(frozen=True)
class LinkHealth:
    """How well the link works, from this side."""

    heartbeat_age_s: float  # inf before the first heartbeat
    telemetry_age_s: float
    packet_loss: float  # fraction of the vehicle's messages missing from its sequence numbers
    received: int
    malformed: int
    duplicate_sysid: bool  # heartbeats with our sysid from two different sources
    unsigned_rejected: int = 0  # unsigned frames from the vehicle dropped because a signing key is set
    other_address: int = 0  # frames with the vehicle's sysid from another address than the latched one, dropped

    def alive(self, heartbeat_timeout_s: float = 3.0) -> bool:
        return self.heartbeat_age_s <= heartbeat_timeout_s


def status_age_s(tel, heartbeat_age_s: float) -> float:
    """Age (s) of the autopilot's newest status message: HEARTBEAT or CURRENT_MODE. PX4 sends the
    first at 1 Hz and the second at 2 Hz; on a lossy link (10 % loss) a lone lost heartbeat would
    already exceed a 1.5 s timeout, three status messages a second do not (0.1 ** 4 per 1.5 s)."""
    mode_age_s = time.monotonic() - tel.mode_mono_s if tel.mode_mono_s is not None else math.inf
    return min(heartbeat_age_s, mode_age_s)


class CommandError(RuntimeError):
    """A command that was not accepted (the MAV_RESULT, or no answer after the retries)."""

    def __init__(self, command: int | str, result: int | None, detail: str | None = None):
        self.command, self.result = command, result
        what = detail or ("no answer" if result is None else f"MAV_RESULT {result}")
        super().__init__(f"command {command}: {what}")


class VehicleLink(Protocol):
    """What the GCS runtime needs from one vehicle, whatever carries it (pymavlink or MAVSDK)."""

    sysid: int

    async def open(self) -> None: ...

    async def close(self) -> None: ...

    async def wait_heartbeat(self, timeout_s: float) -> bool: ...

    async def command(self, command: int, *params: float, timeout_s: float = 0.5, retries: int = 5) -> int: ...

    async def arm(self, ready: Callable[[], bool] | None = None) -> None: ...

    async def disarm(self, force: bool = False) -> None: ...

    async def set_mode(self, name: str) -> None: ...

    async def land(self) -> None: ...

    async def set_message_interval(self, message_id: int, interval_s: float) -> None: ...

    async def request_message(self, message_id: int) -> None: ...

    async def set_param(self, name: str, value: float, integer: bool = False) -> None: ...

    def send_attitude(self, q_NED_FRD: tuple[float, float, float, float], thrust_norm: float) -> None: ...

    def telemetry(self) -> VehicleTelemetry: ...

    def health(self) -> LinkHealth: ...
