"""What a PX4 vehicle does with MAVLink, as a pure state machine (no sockets, time passed in).

Covers what the GCS and common clients use (see ../shared/docs/px4-mavlink-facts.md): arming and
disarming with COMMAND_ACK (idempotent; unused params arrive as NaN), auto-disarm on the ground,
set-mode rules with OFFBOARD refused unless setpoints are fresher than COM_OF_LOSS_T, offboard loss
failing over to Hold or Land (COM_OBL_RC_ACT), Hold / Land / Takeoff flown by an onboard position
controller, SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED in OFFBOARD, and the parameters
the model uses. The emulator turns its outputs into messages and its setpoints into plant inputs.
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
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED = 1, 128
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2
MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING = 3, 4
MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF = 400, 176, 21, 22
MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE = 511, 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_GET_HOME_POSITION = 520, 410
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


DEFAULT_PARAMS: dict[str, float] = {
    "MPC_THR_HOVER": 0.5,
    "MC_ROLL_P": 12.0,
    "COM_OF_LOSS_T": 1.0,
    "COM_OBL_RC_ACT": 5.0,  # 4 Land, 5 Hold
    "COM_DISARM_PRFLT": 10.0,
    "COM_DISARM_LAND": 2.0,
    "MIS_TAKEOFF_ALT": 2.5,
    "MPC_Z_VEL_MAX_DN": 1.0,
    "MPC_LAND_SPEED": 0.7,
    "MAV_SYS_ID": 1.0,
}


# PX4 declares these INT32; on the wire their bytes travel in PARAM_VALUE's float field (bytewise).
INT_PARAMS = frozenset({"COM_OBL_RC_ACT", "MAV_SYS_ID"})


@dataclass
class Ack:
    command: int
    result: int


@dataclass
class Px4Vehicle:
    """One vehicle's flight-stack behaviour. Times are seconds of simulated time."""

    sysid: int
    mass_kg: float
    ground_z_m: float
    params: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_PARAMS))
    armed: bool = False
    mode: Px4Mode = Px4Mode.HOLD
    armed_at_s: float = 0.0
    landed_since_s: float | None = 0.0
    last_setpoint_s: float = -math.inf
    offboard_attitude: VehicleSetpoint | None = None
    offboard_position_W_m: tuple[float, float] | None = None
    hold_W_m: tuple[float, float] | None = None
    took_off: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)
    _z_integral: float = 0.0

    def __post_init__(self):
        self.params["MAV_SYS_ID"] = float(self.sysid)

    # -- what the heartbeat says ----------------------------------------------------------------
    @property
    def base_mode(self) -> int:
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)

    def custom_mode_word(self) -> int:
        return self.mode.custom_mode

    @property
    def system_status(self) -> int:
        return MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY

    def landed_state(self, landed: bool) -> int:
        if landed:
            return MAV_LANDED_STATE_ON_GROUND
        if self.mode is Px4Mode.TAKEOFF:
            return MAV_LANDED_STATE_TAKEOFF
        if self.mode is Px4Mode.LAND:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    # -- inputs -----------------------------------------------------------------------------
    def setpoint_fresh(self, now_s: float) -> bool:
        return now_s - self.last_setpoint_s <= self.params["COM_OF_LOSS_T"]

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
            return Ack(cmd, self.set_mode(Px4Mode.TAKEOFF, now_s, state) if self.armed else MAV_RESULT_DENIED)
        if cmd == MAV_CMD_NAV_LAND:
            return Ack(cmd, self.set_mode(Px4Mode.LAND, now_s, state))
        if cmd in (
            MAV_CMD_SET_MESSAGE_INTERVAL,
            MAV_CMD_REQUEST_MESSAGE,
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            MAV_CMD_GET_HOME_POSITION,
        ):
            return Ack(cmd, MAV_RESULT_ACCEPTED)  # the emulator does the sending
        return Ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _arm(self, arm: float, force: float, now_s: float, landed: bool) -> int:
        if not math.isfinite(arm):
            return MAV_RESULT_DENIED
        if arm >= 0.5:
            if not self.armed:
                self.armed, self.armed_at_s, self.took_off = True, now_s, False
                self.landed_since_s = now_s if landed else None
                self._z_integral = 0.0
                self.events.append((now_s, "armed"))
            return MAV_RESULT_ACCEPTED
        if self.armed and not landed and force != PX4_FORCE_DISARM_MAGIC:
            return MAV_RESULT_DENIED  # PX4 refuses to disarm in the air unless forced
        self._disarm(now_s, "disarmed by command")
        return MAV_RESULT_ACCEPTED

    def _disarm(self, now_s: float, why: str) -> None:
        if self.armed:
            self.armed = False
            self.events.append((now_s, why))
        if self.mode in (Px4Mode.OFFBOARD, Px4Mode.TAKEOFF, Px4Mode.LAND):
            self.mode = Px4Mode.HOLD
        self.hold_W_m = None

    def set_mode(self, mode: Px4Mode, now_s: float, state: VehicleState) -> int:
        if mode is Px4Mode.OFFBOARD and not self.setpoint_fresh(now_s):
            return MAV_RESULT_TEMPORARILY_REJECTED
        if mode is Px4Mode.POSCTL:
            return MAV_RESULT_DENIED  # needs a stick (RC) input, which an emulated vehicle has not
        if mode is not self.mode:
            self.events.append((now_s, f"mode {self.mode.name} -> {mode.name}"))
            self.mode = mode
            self.hold_W_m = tuple(float(v) for v in state.p_W_m)
            self._z_integral = 0.0
        return MAV_RESULT_ACCEPTED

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
        """Run the failsafes and timers; return what the attitude loop should fly (None: motors off)."""
        if self.armed and self.mode is Px4Mode.OFFBOARD and not self.setpoint_fresh(now_s):
            fallback = Px4Mode.LAND if int(self.params["COM_OBL_RC_ACT"]) == 4 else Px4Mode.HOLD
            self.events.append((now_s, f"offboard setpoints lost: failsafe to {fallback.name}"))
            self.mode = fallback
            self.hold_W_m = tuple(float(v) for v in state.p_W_m)
        if self.armed:
            if not landed:
                self.took_off, self.landed_since_s = True, None
            elif self.landed_since_s is None:
                self.landed_since_s = now_s
            if landed and not self.took_off and now_s - self.armed_at_s > self.params["COM_DISARM_PRFLT"]:
                self._disarm(now_s, "auto-disarmed: no takeoff")
            elif landed and self.took_off and now_s - self.landed_since_s > self.params["COM_DISARM_LAND"]:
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
                self.mode = Px4Mode.HOLD
                self.hold_W_m = (y, target)
                self.events.append((now_s, "takeoff complete: HOLD"))
            return self._position_control((y, target), state, 0.0, dt_s, climb_limit=1.0)
        if self.mode is Px4Mode.LAND:
            return self._position_control((y, state.p_W_m[1]), state, -self.params["MPC_LAND_SPEED"], dt_s)
        return self._position_control((y, z), state, 0.0, dt_s)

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
