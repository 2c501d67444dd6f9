"""What a PX4 vehicle does with MAVLink, as a pure state machine (no sockets, time passed in).

Covers what the GCS and common clients use (see ../shared/docs/px4-mavlink-facts.md): arming and
disarming with COMMAND_ACK (idempotent; unused params arrive as NaN), auto-disarm on the ground,
set-mode rules with OFFBOARD refused unless setpoints are fresher than COM_OF_LOSS_T, offboard loss
failing over to Hold or Land (COM_OBL_RC_ACT), Hold / Land / Takeoff flown by an onboard position
controller, SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED in OFFBOARD, and the parameters
the model uses. The emulator turns its outputs into messages and its setpoints into plant inputs.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.types import VehicleSetpoint, VehicleState

# MAVLink constants used here (common.xml).
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 3, 4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED = 1, 128
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2
MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING = 3, 4
CMD_ARM_DISARM, CMD_DO_SET_MODE, CMD_NAV_LAND, CMD_NAV_TAKEOFF = 400, 176, 21, 22
CMD_SET_MESSAGE_INTERVAL, CMD_REQUEST_MESSAGE, CMD_REQUEST_CAPABILITIES, CMD_GET_HOME = 511, 512, 520, 410
ARM_FORCE_MAGIC = 21196


class Mode(enum.Enum):
    """PX4 modes the model flies, with their custom_mode (main << 16) | (sub << 24)."""

    OFFBOARD = (6, 0)
    HOLD = (4, 3)  # AUTO.LOITER
    TAKEOFF = (4, 2)
    LAND = (4, 6)
    POSCTL = (3, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> "Mode | None":
        for m in cls:
            if m.value == (main, sub) or (main in (3, 6) and m.value[0] == main):
                return m
        if main == 4 and sub == 5:  # AUTO.RTL: land where it is (there is no home to return to)
            return cls.LAND
        return None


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
    mode: Mode = Mode.HOLD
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
        if self.mode is Mode.TAKEOFF:
            return MAV_LANDED_STATE_TAKEOFF
        if self.mode is Mode.LAND:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    # -- inputs -----------------------------------------------------------------------------
    def setpoint_fresh(self, now_s: float) -> bool:
        return now_s - self.last_setpoint_s <= self.params["COM_OF_LOSS_T"]

    def command(self, cmd: int, p: list[float], now_s: float, state: VehicleState, landed: bool) -> Ack:
        """Handle a COMMAND_LONG; the result is what PX4 would acknowledge. Never raises."""
        p = [float(x) for x in p] + [math.nan] * (7 - len(p))
        if cmd == CMD_ARM_DISARM:
            return Ack(cmd, self._arm(p[0], p[1], now_s, landed))
        if cmd == CMD_DO_SET_MODE:
            base, main = p[0], p[1]
            if not (math.isfinite(base) and math.isfinite(main)) or not int(base) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return Ack(cmd, MAV_RESULT_DENIED)
            mode = Mode.from_main_sub(int(p[1]), int(p[2]) if math.isfinite(p[2]) else 0)
            return Ack(cmd, self.set_mode(mode, now_s, state) if mode else MAV_RESULT_UNSUPPORTED)
        if cmd == CMD_NAV_TAKEOFF:
            return Ack(cmd, self.set_mode(Mode.TAKEOFF, now_s, state) if self.armed else MAV_RESULT_DENIED)
        if cmd == CMD_NAV_LAND:
            return Ack(cmd, self.set_mode(Mode.LAND, now_s, state))
        if cmd in (CMD_SET_MESSAGE_INTERVAL, CMD_REQUEST_MESSAGE, CMD_REQUEST_CAPABILITIES, CMD_GET_HOME):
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
        if self.armed and not landed and force != ARM_FORCE_MAGIC:
            return MAV_RESULT_DENIED  # PX4 refuses to disarm in the air unless forced
        self._disarm(now_s, "disarmed by command")
        return MAV_RESULT_ACCEPTED

    def _disarm(self, now_s: float, why: str) -> None:
        if self.armed:
            self.armed = False
            self.events.append((now_s, why))
        if self.mode in (Mode.OFFBOARD, Mode.TAKEOFF, Mode.LAND):
            self.mode = Mode.HOLD
        self.hold_W_m = None

    def set_mode(self, mode: Mode, now_s: float, state: VehicleState) -> int:
        if mode is Mode.OFFBOARD and not self.setpoint_fresh(now_s):
            return MAV_RESULT_TEMPORARILY_REJECTED
        if mode is Mode.POSCTL:
            return MAV_RESULT_DENIED  # needs a stick (RC) input, which an emulated vehicle has not
        if mode is not self.mode:
            self.events.append((now_s, f"mode {self.mode.name} -> {mode.name}"))
            self.mode = mode
            self.hold_W_m = tuple(float(v) for v in state.p_W_m)
            self._z_integral = 0.0
        return MAV_RESULT_ACCEPTED

    def attitude_target(self, q: tuple, thrust: float, type_mask: int, now_s: float) -> bool:
        """SET_ATTITUDE_TARGET: proof of life unless attitude and rates are all ignored. Bad values drop it."""
        attitude_ignored, thrust_ignored = bool(type_mask & 128), bool(type_mask & 64)
        rates_ignored = (type_mask & 7) == 7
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
        if type_mask & 0b111 == 0b111 or not (math.isfinite(east_m) and math.isfinite(down_m)):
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
        if self.armed and self.mode is Mode.OFFBOARD and not self.setpoint_fresh(now_s):
            fallback = Mode.LAND if int(self.params["COM_OBL_RC_ACT"]) == 4 else Mode.HOLD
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
        if self.mode is Mode.OFFBOARD:
            if self.offboard_attitude is not None:
                return self.offboard_attitude
            if self.offboard_position_W_m is not None:
                return self._position_control(self.offboard_position_W_m, state, 0.0, dt_s)
        if self.hold_W_m is None:
            self.hold_W_m = tuple(float(v) for v in state.p_W_m)
        y, z = self.hold_W_m
        if self.mode is Mode.TAKEOFF:
            target = self.ground_z_m + self.params["MIS_TAKEOFF_ALT"]
            if state.p_W_m[1] >= target - 0.1:
                self.mode = Mode.HOLD
                self.hold_W_m = (y, target)
                self.events.append((now_s, "takeoff complete: HOLD"))
            return self._position_control((y, target), state, 0.0, dt_s, climb_limit=1.0)
        if self.mode is Mode.LAND:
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
