"""What a PX4 vehicle does with MAVLink, as a pure state machine (no sockets, time passed in).

Covers what the GCS and common clients use, as measured on PX4 v1.16 SITL (../shared/px4-sitl/README.md
and tests/integration/test_px4_conformance.py): arming and disarming with COMMAND_ACK (idempotent;
unused params arrive as NaN) and PX4's STATUSTEXTs; while disarmed any mode is accepted, OFFBOARD
included, but ARM is refused in OFFBOARD without setpoints fresher than COM_OF_LOSS_T (and in Land or
Position, which need a landing to end or RC); offboard loss failing over to COM_OBL_RC_ACT's mode
(0 Position, 4 Land, 5 Hold) with system_status CRITICAL, and back to OFFBOARD when the stream
resumes; a land detector seconds behind touchdown, auto-disarm after it (COM_DISARM_LAND) or without
takeoff (COM_DISARM_PRFLT), and after a disarm the last mode the user chose that allows arming;
Hold / Land / Takeoff / Position flown by an onboard position controller; SET_ATTITUDE_TARGET and
SET_POSITION_TARGET_LOCAL_NED in OFFBOARD; the parameters the model uses, with PX4's defaults.
The emulator turns its outputs into messages and its setpoints into plant inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.px4_modes import PX4_FORCE_DISARM_MAGIC, Px4Mode
from gcs.core.types import VehicleSetpoint, VehicleState

# MAVLink values used here, typed in rather than taken from pymavlink's generated enums: this module is
# pure (numpy and the standard library only). Named exactly as in pymavlink's common dialect, where
# tests/unit/test_px4_model.py checks every one of them so they cannot drift.
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 3, 4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_AUTO_ENABLED, MAV_MODE_FLAG_GUIDED_ENABLED = 1, 4, 8
MAV_MODE_FLAG_STABILIZE_ENABLED, MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED = 16, 64, 128
MAV_STATE_UNINIT, MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 0, 3, 4, 5
MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO = 2, 6
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2
MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING = 3, 4
MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF = 400, 176, 21, 22
MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE = 511, 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_GET_HOME_POSITION = 520, 410
MAVLINK_MSG_ID_HEARTBEAT = 0
ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE, ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE = 1, 2
ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE = 4
ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE, ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE = 64, 128
POSITION_TARGET_TYPEMASK_X_IGNORE, POSITION_TARGET_TYPEMASK_Y_IGNORE, POSITION_TARGET_TYPEMASK_Z_IGNORE = 1, 2, 4

RATES_IGNORED = (
    ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
POSITION_IGNORED = (
    POSITION_TARGET_TYPEMASK_X_IGNORE | POSITION_TARGET_TYPEMASK_Y_IGNORE | POSITION_TARGET_TYPEMASK_Z_IGNORE
)
AUTO_RTL = (4, 5)  # PX4's (main, sub) for Return


def requested_mode(main: int, sub: int) -> Px4Mode | None:
    """The mode flown for a DO_SET_MODE's (main, sub): AUTO.RTL lands where it is (an emulated vehicle
    has no home to return to); others as ``Px4Mode.from_main_sub``."""
    return Px4Mode.LAND if (main, sub) == AUTO_RTL else Px4Mode.from_main_sub(main, sub)


# PX4 v1.16's defaults (measured on its SITL). MPC_THR_HOVER and MC_ROLL_P are set from each
# vehicle's configuration ([vehicle]) by FlightStacks: the plant flies what the config says.
DEFAULT_PARAMS: dict[str, float] = {
    "MPC_THR_HOVER": 0.5,
    "MC_ROLL_P": 6.5,
    "COM_OF_LOSS_T": 1.0,
    "COM_OBL_RC_ACT": 0.0,  # 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold
    "COM_DISARM_PRFLT": 10.0,
    "COM_DISARM_LAND": 2.0,
    "MIS_TAKEOFF_ALT": 2.5,
    "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_LAND_SPEED": 0.7,
    "MPC_LAND_CRWL": 0.3,
    "MPC_JERK_AUTO": 4.0,  # Land's trajectory smoother (jerk, acceleration limits)
    "MPC_ACC_UP_MAX": 4.0,
    "MPC_ACC_DOWN_MAX": 3.0,
    "MAV_SYS_ID": 1.0,
}


# PX4 declares these INT32; on the wire their bytes travel in PARAM_VALUE's float field (bytewise).
INT_PARAMS = frozenset({"COM_OBL_RC_ACT", "MAV_SYS_ID"})

# Land: PX4 v1.16 (MPC_LAND_ALT3 1 m on its range finder) slows to MPC_LAND_CRWL about 0.7-0.8 m above
# the ground; its land detector says "Landing detected" about 4.5 s after touchdown (11 s after a Land
# from 2.5 m) and the preflight auto-disarm fires about 1.2 s after COM_DISARM_PRFLT (11.2 s for 10 s).
LAND_CRAWL_HEIGHT_M = 0.7
LAND_DETECT_DELAY_S = 4.5
PREFLIGHT_DISARM_EXTRA_S = 1.2

# PX4's STATUSTEXTs (v1.16 ends each with a tab; a client strips it).
TEXT_ARMED = (MAV_SEVERITY_INFO, "Armed by external command")
TEXT_ARM_DENIED = (MAV_SEVERITY_CRITICAL, "Arming denied: Resolve system health failures first")
TEXT_DISARMED = (MAV_SEVERITY_INFO, "Disarmed by external command")
TEXT_DISARM_DENIED = (MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
TEXT_PREFLIGHT_DISARM = (MAV_SEVERITY_INFO, "Disarmed by auto preflight disarming")
TEXT_LANDED_DISARM = (MAV_SEVERITY_INFO, "Disarmed by landing")
TEXT_FAILSAFE = (MAV_SEVERITY_CRITICAL, "Failsafe activated")
TEXT_LAND = (MAV_SEVERITY_INFO, "Landing at current position")
TEXT_LANDING_DETECTED = (MAV_SEVERITY_INFO, "Landing detected")
TEXT_TAKEOFF_DETECTED = (MAV_SEVERITY_INFO, "Takeoff detected")
MAX_TEXTS = 32
MODE_NAMES = {Px4Mode.OFFBOARD: "Offboard", Px4Mode.POSCTL: "Position"}

# HEARTBEAT base_mode flags per mode (PX4 v1.16: 29 disarmed Hold, 145 armed OFFBOARD, 157 armed Land,
# 209 armed Position); OFFBOARD sets STABILIZE only once a setpoint ever arrived (1 before that).
AUTO_FLAGS = MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
MODE_FLAGS = {
    Px4Mode.HOLD: AUTO_FLAGS,
    Px4Mode.TAKEOFF: AUTO_FLAGS,
    Px4Mode.LAND: AUTO_FLAGS,
    Px4Mode.POSCTL: MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED,
    Px4Mode.OFFBOARD: MAV_MODE_FLAG_STABILIZE_ENABLED,
}


# CURRENT_MODE's standard_mode (MAV_STANDARD_MODE) per mode, PX4 v1.16 (measured on SITL: Position 1,
# Land 7; Hold and Offboard 0, non-standard). Takeoff: PX4's mapping of AUTO_TAKEOFF.
STANDARD_MODES = {Px4Mode.POSCTL: 1, Px4Mode.LAND: 7, Px4Mode.TAKEOFF: 8}


def offboard_loss_mode(action: int) -> Px4Mode:
    """COM_OBL_RC_ACT's failover mode: Position for 0-2 (with no RC, PX4 holds its position), Land for
    Return (3, an emulated vehicle has no home) and Land (4), Hold otherwise."""
    if action in (0, 1, 2):
        return Px4Mode.POSCTL
    return Px4Mode.LAND if action in (3, 4) else Px4Mode.HOLD


@dataclass
class VerticalSmoother:
    """PX4's trajectory smoother on one axis, as Land uses it: the speed setpoint goes to its target
    with bounded jerk and acceleration (the acceleration follows sqrt(2 jerk |speed error|), the
    largest from which it can still come to zero on the target at full jerk), the position setpoint
    integrates it. Up is +."""

    z_m: float
    vz_mps: float
    az_mps2: float = 0.0

    def step(self, target_mps: float, dt_s: float, jerk_mps3: float, acc_up_mps2: float, acc_down_mps2: float) -> None:
        gap = target_mps - self.vz_mps
        limit = acc_up_mps2 if gap > 0.0 else acc_down_mps2
        wanted = math.copysign(min(math.sqrt(2.0 * jerk_mps3 * abs(gap)), limit), gap)
        step = jerk_mps3 * dt_s
        self.az_mps2 += max(-step, min(step, wanted - self.az_mps2))
        self.vz_mps += self.az_mps2 * dt_s
        if (target_mps - self.vz_mps) * gap <= 0.0:  # reached (or just passed) the target: hold it
            self.vz_mps, self.az_mps2 = target_mps, 0.0
        self.z_m += self.vz_mps * dt_s


@dataclass
class Ack:
    command: int
    result: int


@dataclass
class Px4Vehicle:
    """One vehicle's flight-stack behaviour. Times are seconds of simulated time.

    ``mode`` is what the heartbeat reports (PX4's navigation state); ``mode_after_disarm`` is the
    last mode the user chose that allows arming (Land does not), which a disarm returns to; ``failsafe``
    is an offboard-loss failover in progress. ``land_detected`` lags the plant's touchdown like PX4's
    land detector. ``texts`` collects (severity, text) STATUSTEXTs for the emulator to send.
    """

    sysid: int
    mass_kg: float
    ground_z_m: float
    gear_height_m: float = 0.0
    params: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_PARAMS))
    armed: bool = False
    mode: Px4Mode = Px4Mode.HOLD
    mode_after_disarm: Px4Mode = Px4Mode.HOLD
    failsafe: bool = False
    armed_at_s: float = 0.0
    land_detected: bool = True
    landed_since_s: float | None = 0.0  # since the land detector said landed
    touchdown_s: float | None = 0.0  # since the plant has been on the ground (armed)
    last_setpoint_s: float = -math.inf
    offboard_attitude: VehicleSetpoint | None = None
    offboard_position_W_m: tuple[float, float] | None = None
    hold_W_m: tuple[float, float] | None = None
    took_off: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)
    texts: list[tuple[int, str]] = field(default_factory=list)
    _z_integral: float = 0.0
    _land_smoother: VerticalSmoother | None = None  # Land's vertical setpoint, from the speed at entry

    def __post_init__(self):
        self.params["MAV_SYS_ID"] = float(self.sysid)

    # -- what the heartbeat says ----------------------------------------------------------------
    @property
    def base_mode(self) -> int:
        flags = MODE_FLAGS[self.mode]
        if self.mode is Px4Mode.OFFBOARD and self.last_setpoint_s == -math.inf:
            flags = 0
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | flags | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def custom_mode_word(self) -> int:
        return self.mode.custom_mode

    def intended_mode(self) -> Px4Mode:
        """The user's mode: the one flown, but in an offboard-loss failover the one it failed over from."""
        return self.mode_after_disarm if self.failsafe else self.mode

    def current_mode(self) -> tuple[int, int, int]:
        """CURRENT_MODE's (standard_mode, custom_mode, intended_custom_mode), as PX4 v1.16 reports them."""
        return STANDARD_MODES.get(self.mode, 0), self.mode.custom_mode, self.intended_mode().custom_mode

    def system_status(self, now_s: float) -> int:
        """ACTIVE armed (CRITICAL in a failsafe); disarmed STANDBY, or UNINIT while arming would be refused."""
        if self.armed:
            return MAV_STATE_CRITICAL if self.failsafe else MAV_STATE_ACTIVE
        return MAV_STATE_STANDBY if self.can_arm(now_s) else MAV_STATE_UNINIT

    def landed_state(self, landed: bool) -> int:
        """EXTENDED_SYS_STATE's landed state: armed, from the land detector; disarmed, from the plant."""
        if self.land_detected if self.armed else landed:
            return MAV_LANDED_STATE_ON_GROUND
        if self.mode is Px4Mode.TAKEOFF:
            return MAV_LANDED_STATE_TAKEOFF
        if self.mode is Px4Mode.LAND:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    # -- inputs -----------------------------------------------------------------------------
    def setpoint_fresh(self, now_s: float) -> bool:
        return now_s - self.last_setpoint_s <= self.params["COM_OF_LOSS_T"]

    def can_arm(self, now_s: float) -> bool:
        """PX4's arming check on the mode: OFFBOARD needs a fresh stream; Land and Position (no RC) refuse."""
        if self.mode is Px4Mode.OFFBOARD:
            return self.setpoint_fresh(now_s)
        return self.mode not in (Px4Mode.LAND, Px4Mode.POSCTL)

    def _say(self, text: tuple[int, str]) -> None:
        self.texts.append(text)
        del self.texts[:-MAX_TEXTS]  # nobody reads them in-process: keep the newest few

    def take_texts(self) -> list[tuple[int, str]]:
        texts, self.texts = self.texts, []
        return texts

    def command(self, cmd: int, p: list[float], now_s: float, state: VehicleState, landed: bool) -> Ack:
        """Handle a COMMAND_LONG; the result is what PX4 would acknowledge. Never raises."""
        p = [float(x) for x in p] + [math.nan] * (7 - len(p))
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            return Ack(cmd, self._arm(p[0], p[1], now_s, landed))
        if cmd == MAV_CMD_DO_SET_MODE:
            base, main = p[0], p[1]
            if not (math.isfinite(base) and math.isfinite(main)) or not int(base) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return Ack(cmd, MAV_RESULT_DENIED)
            mode = requested_mode(int(p[1]), int(p[2]) if math.isfinite(p[2]) else 0)
            return Ack(cmd, self.set_mode(mode, now_s, state) if mode else MAV_RESULT_UNSUPPORTED)
        if cmd == MAV_CMD_NAV_TAKEOFF:
            result = self.set_mode(Px4Mode.TAKEOFF, now_s, state)
            if result == MAV_RESULT_ACCEPTED and not math.isfinite(p[6]):
                alt = self.params["MIS_TAKEOFF_ALT"]
                self._say((MAV_SEVERITY_INFO, f"Using default takeoff altitude: {alt:.1f} m"))
            return Ack(cmd, result)
        if cmd == MAV_CMD_NAV_LAND:
            result = self.set_mode(Px4Mode.LAND, now_s, state)
            if result == MAV_RESULT_ACCEPTED:
                self._say(TEXT_LAND)
            return Ack(cmd, result)
        if cmd == MAV_CMD_SET_MESSAGE_INTERVAL and math.isfinite(p[0]) and int(p[0]) == MAVLINK_MSG_ID_HEARTBEAT:
            return Ack(cmd, MAV_RESULT_FAILED)  # PX4: the heartbeat stays at 1 Hz
        if cmd in (
            MAV_CMD_SET_MESSAGE_INTERVAL,
            MAV_CMD_REQUEST_MESSAGE,
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            MAV_CMD_GET_HOME_POSITION,
        ):
            return Ack(cmd, MAV_RESULT_ACCEPTED)  # the emulator does the sending (and refuses what it cannot)
        return Ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _arm(self, arm: float, force: float, now_s: float, landed: bool) -> int:
        if not math.isfinite(arm):
            return MAV_RESULT_DENIED
        if arm >= 0.5:
            if not self.armed:
                if not self.can_arm(now_s):
                    self._say(TEXT_ARM_DENIED)
                    return MAV_RESULT_TEMPORARILY_REJECTED
                self.armed, self.armed_at_s, self.took_off = True, now_s, False
                self.land_detected = landed
                self.landed_since_s = self.touchdown_s = now_s if landed else None
                self._z_integral = 0.0
                self.events.append((now_s, "armed"))
                self._say(TEXT_ARMED)
            return MAV_RESULT_ACCEPTED
        if self.armed and not self.land_detected and force != PX4_FORCE_DISARM_MAGIC:
            self._say(TEXT_DISARM_DENIED)
            return MAV_RESULT_TEMPORARILY_REJECTED  # PX4 refuses to disarm in the air unless forced
        if self.armed:
            self._say(TEXT_DISARMED)
        self._disarm(now_s, "disarmed by command")
        return MAV_RESULT_ACCEPTED

    def _disarm(self, now_s: float, why: str) -> None:
        if self.armed:
            self.armed = False
            self.events.append((now_s, why))
        if self.mode is not self.mode_after_disarm:
            self.events.append((now_s, f"mode {self.mode.name} -> {self.mode_after_disarm.name} (disarmed)"))
        self.mode, self.failsafe, self.hold_W_m = self.mode_after_disarm, False, None

    def set_mode(self, mode: Px4Mode, now_s: float, state: VehicleState) -> int:
        """A mode the user (or a command) chose: any while disarmed; armed, OFFBOARD needs a fresh stream
        and Position an RC, which an emulated vehicle has not."""
        if self.armed and (mode is Px4Mode.POSCTL or (mode is Px4Mode.OFFBOARD and not self.setpoint_fresh(now_s))):
            self._say((MAV_SEVERITY_CRITICAL, f"Switching to {MODE_NAMES[mode]} is currently not available"))
            return MAV_RESULT_TEMPORARILY_REJECTED
        if mode is not Px4Mode.LAND:
            self.mode_after_disarm = mode
        self.failsafe = False
        self._enter(mode, now_s, state)
        return MAV_RESULT_ACCEPTED

    def _enter(self, mode: Px4Mode, now_s: float, state: VehicleState, why: str = "") -> None:
        if mode is not self.mode:
            self.events.append((now_s, why or f"mode {self.mode.name} -> {mode.name}"))
            self.mode = mode
            self.hold_W_m = tuple(float(v) for v in state.p_W_m)
            self._z_integral = 0.0
            self._land_smoother = None

    def attitude_target(self, q: tuple, thrust: float, type_mask: int, now_s: float) -> bool:
        """SET_ATTITUDE_TARGET: proof of life unless attitude and rates are all ignored. Bad values drop it."""
        attitude_ignored = bool(type_mask & ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
        thrust_ignored = bool(type_mask & ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
        rates_ignored = type_mask & RATES_IGNORED == RATES_IGNORED
        if attitude_ignored and rates_ignored:
            return False
        if not attitude_ignored:
            n = math.sqrt(sum(c * c for c in q))
            if not (math.isfinite(n) and 0.5 < n < 1.5):
                return False
            q = tuple(c / n for c in q)
        if not thrust_ignored and not (math.isfinite(thrust) and -1.0 <= thrust <= 1.0):
            return False
        self.last_setpoint_s = now_s
        previous = self.offboard_attitude
        q_use = q if not attitude_ignored else (previous.q_NED_FRD if previous else (1.0, 0.0, 0.0, 0.0))
        thrust_use = max(0.0, thrust) if not thrust_ignored else (previous.thrust_norm if previous else 0.0)
        self.offboard_attitude = VehicleSetpoint(q_use, thrust_use)
        self.offboard_position_W_m = None
        return True

    def position_target(self, east_m: float, down_m: float, type_mask: int, now_s: float) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED with a position: proof of life, flown by the position loop."""
        if type_mask & POSITION_IGNORED == POSITION_IGNORED or not (math.isfinite(east_m) and math.isfinite(down_m)):
            return False
        self.last_setpoint_s = now_s
        self.offboard_position_W_m = (east_m, -down_m)
        self.offboard_attitude = None
        return True

    def set_param(self, name: str, value: float) -> bool:
        if name not in self.params or not math.isfinite(value):
            return False
        self.params[name] = float(value)
        return True

    # -- each step ------------------------------------------------------------------------------
    def update(self, now_s: float, dt_s: float, state: VehicleState, landed: bool) -> VehicleSetpoint | None:
        """Run the failsafes, the land detector and the timers; return what the attitude loop should fly
        (None: motors off)."""
        self._offboard_failover(now_s, state)
        if self.armed:
            self._detect_land(now_s, landed)
            if self.land_detected and not self.took_off:
                if now_s - self.armed_at_s > self.params["COM_DISARM_PRFLT"] + PREFLIGHT_DISARM_EXTRA_S:
                    self._say(TEXT_PREFLIGHT_DISARM)
                    self._disarm(now_s, "auto-disarmed: no takeoff")
            elif self.land_detected and self.landed_since_s is not None:
                if now_s - self.landed_since_s >= self.params["COM_DISARM_LAND"]:
                    self._say(TEXT_LANDED_DISARM)
                    self._disarm(now_s, "auto-disarmed after landing")
        if not self.armed:
            return None
        if self.mode is Px4Mode.OFFBOARD:
            if self.offboard_attitude is not None:
                return self.offboard_attitude
            if self.offboard_position_W_m is not None:
                return self._position_control(self.offboard_position_W_m, state, 0.0, dt_s)
        if self.hold_W_m is None:
            self.hold_W_m = tuple(float(v) for v in state.p_W_m)
        y, z = self.hold_W_m
        if self.mode is Px4Mode.TAKEOFF:
            target = self.ground_z_m + self.params["MIS_TAKEOFF_ALT"]
            if state.p_W_m[1] >= target - 0.1:
                self.mode = self.mode_after_disarm = Px4Mode.HOLD  # PX4: the user's mode becomes Hold
                self.hold_W_m = (y, target)
                self.events.append((now_s, "takeoff complete: HOLD"))
            return self._position_control((y, target), state, 0.0, dt_s, climb_limit=1.0)
        if self.mode is Px4Mode.LAND:
            height_m = state.p_W_m[1] - self.gear_height_m - self.ground_z_m
            speed = self.params["MPC_LAND_SPEED"] if height_m > LAND_CRAWL_HEIGHT_M else self.params["MPC_LAND_CRWL"]
            if self._land_smoother is None:  # PX4's smoother starts from the vehicle's state
                self._land_smoother = VerticalSmoother(float(state.p_W_m[1]), float(state.v_W_mps[1]))
            p = self.params
            sm = self._land_smoother
            sm.step(-speed, dt_s, p["MPC_JERK_AUTO"], p["MPC_ACC_UP_MAX"], p["MPC_ACC_DOWN_MAX"])
            return self._position_control((y, sm.z_m), state, sm.vz_mps, dt_s)
        return self._position_control((y, z), state, 0.0, dt_s)

    def _offboard_failover(self, now_s: float, state: VehicleState) -> None:
        """Offboard loss fails over to COM_OBL_RC_ACT's mode; a stream that resumes brings OFFBOARD back."""
        fresh = self.setpoint_fresh(now_s)
        if self.armed and self.mode is Px4Mode.OFFBOARD and not fresh:
            fallback = offboard_loss_mode(int(self.params["COM_OBL_RC_ACT"]))
            self._enter(fallback, now_s, state, f"offboard setpoints lost: failsafe to {fallback.name}")
            self.failsafe = True
            self._say(TEXT_FAILSAFE)
        elif self.failsafe and fresh and self.mode_after_disarm is Px4Mode.OFFBOARD:
            self._enter(Px4Mode.OFFBOARD, now_s, state, "offboard setpoints back: OFFBOARD")
            self.failsafe = False

    def _detect_land(self, now_s: float, landed: bool) -> None:
        """PX4's land detector: takeoff at once, landing LAND_DETECT_DELAY_S after the touchdown."""
        if not landed:
            self.touchdown_s = self.landed_since_s = None
            if self.land_detected:
                self.land_detected, self.took_off = False, True
                self._say(TEXT_TAKEOFF_DETECTED)
            return
        if self.touchdown_s is None:
            self.touchdown_s = now_s
        if not self.land_detected and now_s - self.touchdown_s >= LAND_DETECT_DELAY_S:
            self.land_detected, self.landed_since_s = True, now_s
            self._say(TEXT_LANDING_DETECTED)

    def _position_control(
        self, target_W_m, state: VehicleState, vz_ff: float, dt_s: float, climb_limit: float = 2.0
    ) -> VehicleSetpoint:
        """A PX4-like position loop: P on position -> velocity, PI on velocity -> acceleration -> tilt, thrust."""
        ey, ez = target_W_m[0] - state.p_W_m[0], target_W_m[1] - state.p_W_m[1]
        vy_sp = max(-2.0, min(2.0, 1.0 * ey))
        vz_sp = max(-self.params["MPC_Z_VEL_MAX_DN"], min(climb_limit, 1.0 * ez + vz_ff))
        ay = 3.0 * (vy_sp - state.v_W_mps[0])
        ez_v = vz_sp - state.v_W_mps[1]
        self._z_integral = max(-5.0, min(5.0, self._z_integral + ez_v * dt_s))
        az = 4.0 * ez_v + 2.0 * self._z_integral
        g = 9.81
        # Thrust only pushes along +b3: like PX4 (MPC_THR_MIN), never ask less than a little upward
        # force, or a vehicle flung upwards would be flipped and driven further up.
        fz = max(g + az, 0.12 * g)
        tilt = max(-0.6, min(0.6, math.atan2(-ay, fz)))
        thrust = self.params["MPC_THR_HOVER"] * math.hypot(ay, fz) / g  # PX4: thrust linear in force
        return VehicleSetpoint(planar_angle_to_q_ned_frd(tilt), max(0.0, min(1.0, thrust)))
