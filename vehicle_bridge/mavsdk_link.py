"""One vehicle through MAVSDK 4.x (the native binding: ctypes over libcmavsdk).

MAVSDK owns the connection (its own sockets and threads), discovers the system, sends the GCS
heartbeat, and runs the command protocol (retries, IN_PROGRESS, ACK matching) and the parameter
protocol (PX4's bytewise INT32 encoding included). Two things go through its MAVLink-direct
plugin instead of the typed plugins, on purpose:

- Setpoints. ``send_attitude`` sends exactly one SET_ATTITUDE_TARGET per call and nothing in
  between. MAVSDK's Offboard plugin re-sends the last setpoint by itself (20 Hz) until ``stop()``:
  a GCS that stops computing setpoints on stale state would then keep the vehicle in OFFBOARD on
  its last command, and PX4's offboard-loss failsafe would never act. This link never creates the
  Offboard plugin, so when the runtime stops calling ``send_attitude`` the stream stops.
- Telemetry, decoded from the messages themselves (``vehicle_bridge.decode``, as the pymavlink
  link does): the Telemetry plugin's positions carry no ``time_boot_ms`` (lockstep needs it), its
  flight mode is an enum rather than PX4's custom_mode word, and its health is not SYS_STATUS's
  sensor bits.

The synchronous binding is used, bridged onto the event loop here: its calls used on the loop are
non-blocking (``send_message`` about 20 us, subscriptions, ``send_command_async``); blocking ones
(adding the connection, parameters) run in the default executor. The ``mavsdk.asyncio`` wrappers
would push every setpoint through a thread pool, which can reorder them.

One ``Mavsdk`` instance per link (a few threads each): a link sees only its own endpoint, as a
pymavlink link sees only its socket, so a vehicle answering on the wrong port is not silently
picked up by another link, and links open and close independently.

Not supported, because mavsdk 4.x exposes no way to do it:
- MAVLink 2 signing: a ``key`` raises ValueError (use the pymavlink backend).
- .tlog recording: ``tlog_path`` is ignored, with a warning (MAVSDK hands out no raw frames).
- ``health()``: ``packet_loss`` is NaN (no sequence numbers), ``malformed`` is 0 (MAVSDK drops
  such frames unseen), ``duplicate_sysid`` is False (MAVSDK merges sources of one sysid).
- ``command()``'s ``timeout_s`` and ``retries``: MAVSDK's own policy applies (an unanswered
  command fails after about 2 s).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from types import SimpleNamespace

from mavsdk import ComponentType, Configuration, LogLevel, Mavsdk, log_subscribe
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkDirectError, MavlinkDirectResult, MavlinkMessage
from mavsdk.plugins.param import Param, ParamError
from pymavlink.dialects.v20 import common as mavlink2

from vehicle_bridge.commands import AUTOPILOT, RATES_IGNORED, CommandVerbs
from vehicle_bridge.decode import AUTOPILOT_KINDS, TELEMETRY_KINDS, apply_message
from vehicle_bridge.link import CommandError, LinkHealth, VehicleTelemetry
from vehicle_bridge.urls import mavsdk_url, parse_url

log = logging.getLogger("catenary.link")
_mavsdk_log = logging.getLogger("catenary.mavsdk")
_LEVELS = {
    LogLevel.DEBUG: logging.DEBUG,
    LogLevel.INFO: logging.INFO,
    LogLevel.WARN: logging.WARNING,
    LogLevel.ERROR: logging.ERROR,
}
_logs_routed = _tlog_warned = False


def _route_mavsdk_logs() -> None:
    """MAVSDK's log lines into Python logging (``catenary.mavsdk``) instead of its own stdout."""
    global _logs_routed
    if not _logs_routed:
        log_subscribe(
            lambda level, message, file, line: _mavsdk_log.log(_LEVELS.get(level, logging.INFO), "%s", message) or True
        )
        _logs_routed = True


def _settle(fut: asyncio.Future, value) -> None:
    if not fut.done():
        fut.set_result(value)


class MavsdkLink(CommandVerbs):
    """A ``VehicleLink`` for one vehicle (sysid) reached at ``url`` (mavutil style), through MAVSDK."""

    def __init__(
        self,
        url: str,
        sysid: int,
        gcs_sysid: int = 255,
        gcs_compid: int = mavlink2.MAV_COMP_ID_MISSIONPLANNER,
        key: bytes | None = None,
        tlog_path=None,
    ):
        if key:
            raise ValueError(
                "the MAVSDK link cannot sign: mavsdk 4.x has no MAVLink 2 signing API "
                '(use [links] backend = "pymavlink", or a vehicle that does not enforce signing)'
            )
        self.url, self.sysid = parse_url(url), sysid
        self._gcs_ids = (gcs_sysid, gcs_compid)
        global _tlog_warned
        if tlog_path is not None and not _tlog_warned:  # once: launch asks for one per vehicle
            log.warning(
                "the MAVSDK link records no .tlog (MAVSDK hands out no raw frames): %s and the like are not written",
                tlog_path,
            )
            _tlog_warned = True
        self._telemetry = VehicleTelemetry(sysid)
        self._heartbeat = asyncio.Event()
        self._received = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._mavsdk: Mavsdk | None = None
        self._direct: MavlinkDirect | None = None
        self._param: Param | None = None
        self._attach_task: asyncio.Task | None = None
        self._param_calls: set[asyncio.Future] = set()  # blocking MAVSDK calls running in the executor

    # -- MAVSDK ---------------------------------------------------------------------------------
    async def open(self) -> None:
        self._loop = asyncio.get_running_loop()
        _route_mavsdk_logs()
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        config.system_id, config.component_id = self._gcs_ids
        self._mavsdk = Mavsdk(config)
        config.destroy()  # Mavsdk keeps its own copy
        target = mavsdk_url(self.url)
        try:
            await self._loop.run_in_executor(None, self._mavsdk.add_any_connection_with_handle, target)
        except Exception as exc:
            self._mavsdk.destroy()
            self._mavsdk = None
            raise OSError(f"MAVSDK could not open {target}: {exc}") from exc
        self._attach_task = asyncio.create_task(self._attach())

    async def _attach(self) -> None:
        """Wait until MAVSDK has discovered our system on this connection, then listen to it."""
        others: set[int] = set()
        while True:
            for system in self._mavsdk.get_systems():
                sid = system.get_system_id()
                if sid == self.sysid:
                    self._direct = MavlinkDirect(system)
                    self._direct.subscribe_message("", self._on_mavsdk_message)
                    self._param = Param(system)
                    return
                if sid not in others:
                    others.add(sid)
                    log.warning("link %s: system %d answers here, not the expected %d", self.url, sid, self.sysid)
            await asyncio.sleep(0.05)

    async def close(self) -> None:
        if self._attach_task is not None:
            self._attach_task.cancel()
            try:
                await self._attach_task
            except (asyncio.CancelledError, Exception):
                pass
        if self._param_calls:  # a plugin must not be destroyed under a call still inside it
            await asyncio.wait(self._param_calls, timeout=5.0)
        # Plugins first (this unsubscribes, so no callback reaches a closed loop), then MAVSDK itself.
        for obj in (self._direct, self._param, self._mavsdk):
            if obj is not None:
                obj.destroy()
        self._direct = self._param = self._mavsdk = None

    def _on_mavsdk_message(self, msg: MavlinkMessage, _user_data) -> None:
        """On MAVSDK's callback thread: stamp the arrival, hand telemetry over to the loop."""
        now = time.monotonic()
        if msg.system_id != self.sysid or self._loop.is_closed():
            return
        self._received += 1  # only this thread writes it
        if msg.message_name in TELEMETRY_KINDS and (
            msg.message_name not in AUTOPILOT_KINDS or msg.component_id == AUTOPILOT
        ):
            self._loop.call_soon_threadsafe(self._on_message, msg.message_name, msg.fields_json, now)

    def _on_message(self, kind: str, fields_json: str, now: float) -> None:
        try:  # MAVSDK's rendering of the frame: whatever it holds is checked by apply_message
            fields = json.loads(fields_json)
        except ValueError:
            fields = None
        if not isinstance(fields, dict):
            log.debug("link %s: %s fields not decodable: %.80s", self.url, kind, fields_json)
            return
        self._telemetry = apply_message(self._telemetry, kind, SimpleNamespace(**fields), now)
        if kind == "HEARTBEAT":
            self._heartbeat.set()

    # -- the interface --------------------------------------------------------------------------
    async def command(self, command: int, *params: float, timeout_s: float = 0.5, retries: int = 5) -> int:
        """COMMAND_LONG through MAVSDK (its retries and timeouts); returns the final MAV_RESULT,
        raises CommandError without one. ``timeout_s``/``retries`` only bound the wait from here."""
        if self._direct is None:
            raise CommandError(command, None, f"vehicle {self.sysid} not discovered on {self.url} yet")
        fields = {"target_system": self.sysid, "target_component": AUTOPILOT, "command": command, "confirmation": 0}
        for i in range(7):  # unused parameters are NaN on the wire (JSON null for MAVSDK)
            x = float(params[i]) if i < len(params) else math.nan
            fields[f"param{i + 1}"] = None if math.isnan(x) else x
        fut = self._loop.create_future()

        def done(result, ack, _user_data):  # on MAVSDK's callback thread
            self._loop.call_soon_threadsafe(_settle, fut, (result, ack.fields_json))

        self._direct.send_command_async(
            MavlinkMessage("COMMAND_LONG", 0, 0, self.sysid, AUTOPILOT, json.dumps(fields)), done
        )
        try:
            result, ack_json = await asyncio.wait_for(fut, max(timeout_s * (retries + 1), 2.5))
        except asyncio.TimeoutError:
            raise CommandError(command, None) from None
        if result != MavlinkDirectResult.SUCCESS:
            raise CommandError(
                command, None, None if result == MavlinkDirectResult.TIMEOUT else f"MAVSDK {result.name}"
            )
        return int(json.loads(ack_json)["result"])

    async def set_param(self, name: str, value: float, integer: bool = False) -> None:
        """PARAM_SET through MAVSDK's parameter protocol (it waits for the vehicle's PARAM_VALUE)."""
        if self._param is None:
            raise CommandError(f"PARAM_SET {name}", None, f"vehicle {self.sysid} not discovered on {self.url} yet")
        setter, wire = (
            (self._param.set_param_int, int(value)) if integer else (self._param.set_param_float, float(value))
        )
        call = self._loop.run_in_executor(None, setter, name, wire)
        self._param_calls.add(call)
        call.add_done_callback(self._param_calls.discard)
        try:
            await asyncio.shield(call)  # cancelling the caller leaves the call to finish (close waits for it)
        except ParamError as exc:
            raise CommandError(f"PARAM_SET {name}", None, f"MAVSDK {exc.result.name}") from None

    def send_attitude(self, q_NED_FRD, thrust_norm: float) -> None:
        """One SET_ATTITUDE_TARGET now (body rates ignored); dropped before the vehicle is discovered."""
        if self._direct is None:
            return
        fields = {
            "time_boot_ms": 0,
            "type_mask": RATES_IGNORED,
            "q": [float(c) for c in q_NED_FRD],
            "body_roll_rate": 0.0,
            "body_pitch_rate": 0.0,
            "body_yaw_rate": 0.0,
            "thrust": float(thrust_norm),
        }
        try:
            self._direct.send_message(
                MavlinkMessage("SET_ATTITUDE_TARGET", 0, 0, self.sysid, AUTOPILOT, json.dumps(fields))
            )
        except MavlinkDirectError as exc:
            log.debug("vehicle %d: setpoint not sent (%s)", self.sysid, exc)

    def telemetry(self) -> VehicleTelemetry:
        return self._telemetry

    def health(self) -> LinkHealth:
        now, t = time.monotonic(), self._telemetry
        return LinkHealth(
            now - t.heartbeat_mono_s if t.heartbeat_mono_s is not None else math.inf,
            now - t.position_mono_s if t.position_mono_s is not None else math.inf,
            math.nan,
            self._received,
            0,
            False,
        )
