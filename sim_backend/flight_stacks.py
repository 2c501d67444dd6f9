"""The physics side of four PX4 vehicles: the plant and each vehicle's flight-stack model, stepped together.

Pure (no sockets, no asyncio, no clock): time is the plant's simulated time. The emulator wraps this
in MAVLink links; an in-process simulation can drive it directly.
"""

from __future__ import annotations

from gcs.core.px4_modes import Px4Mode
from gcs.core.types import VehicleState
from sim_backend.plant import Plant
from sim_backend.px4_model import Ack, Px4Vehicle

FLIGHT_STACK_PERIOD_S = 0.01  # PX4's commander and position loop, 100 Hz


class FlightStacks:
    """The ``Plant`` and one ``Px4Vehicle`` per quadrotor; vehicle ``j`` (0-3) is MAVLink sysid ``j + 1``.

    Units are SI (m, s, rad, N) in the plant's planar world frame W (y east, z up); times are seconds
    of simulated time, ``t_s`` (the plant's clock), which is the ``now_s`` every model call gets.

    Rates. ``advance(steps)`` runs physics steps of ``plant.dt_s`` (``[sim] physics_rate_hz``, 1 kHz
    in the configs). Before every ``px4_every``-th step (100 Hz, counted from construction) each
    vehicle's flight stack runs: failsafes (offboard loss after COM_OF_LOSS_T), auto-disarm, and what
    its mode flies (OFFBOARD's setpoint, or the position loop of Hold / Land / Takeoff); the result is
    held as the plant's attitude setpoint, or the motors stop when disarmed. The plant's onboard
    attitude loop runs inside ``Plant`` at its own rate (VehicleParams.onboard_rate_hz).

    Inputs between steps take effect at the current ``t_s``: ``attitude_target`` is SET_ATTITUDE_TARGET
    (in OFFBOARD it reaches the attitude loop at once, as PX4 forwards it without waiting for the
    100 Hz cycle), ``command`` is COMMAND_LONG, ``set_param`` is PARAM_SET. What happened is logged in
    ``plant.events`` and each ``vehicles[j].events``.
    """

    def __init__(self, plant: Plant):
        self.plant = plant
        self.px4_every = max(1, round(FLIGHT_STACK_PERIOD_S / plant.dt_s))
        self._k = 0  # physics steps taken: the flight stacks run when it is a multiple of px4_every
        self.vehicles: list[Px4Vehicle] = []
        for j, vp in enumerate(plant.params.vehicles):
            model = Px4Vehicle(j + 1, vp.mass_kg, plant.params.ground_z_m, vp.gear_height_m)
            model.params["MPC_THR_HOVER"], model.params["MC_ROLL_P"] = vp.thr_hover, vp.mc_roll_p
            self.vehicles.append(model)

    @property
    def t_s(self) -> float:
        return self.plant.state.t_s

    def vehicle_state(self, j: int) -> VehicleState:
        return self.plant.vehicle_state(j)

    def landed(self, j: int) -> bool:
        """On its gear on the ground and not climbing fast: what PX4's land detector would say."""
        v, vp = self.plant.state.vehicles[j], self.plant.params.vehicles[j]
        return v[1] - vp.gear_height_m - self.plant.params.ground_z_m < 0.03 and abs(v[4]) < 0.3

    # -- inputs ---------------------------------------------------------------------------------
    def command(self, j: int, command: int, params: list[float]) -> Ack:
        """A COMMAND_LONG (MAV_CMD, param1-7; missing ones NaN) to vehicle ``j``: what it acknowledges."""
        return self.vehicles[j].command(command, params, self.t_s, self.vehicle_state(j), self.landed(j))

    def attitude_target(self, j: int, q_NED_FRD: tuple, thrust_norm: float, type_mask: int) -> bool:
        """A SET_ATTITUDE_TARGET to vehicle ``j``; False if it was dropped as invalid (no proof of life)."""
        model = self.vehicles[j]
        if not model.attitude_target(tuple(q_NED_FRD), thrust_norm, type_mask, self.t_s):
            return False
        if model.armed and model.mode is Px4Mode.OFFBOARD:
            self.plant.set_setpoint(j, model.offboard_attitude)
        return True

    def set_param(self, j: int, name: str, value: float) -> bool:
        """A PARAM_SET to vehicle ``j``; False if refused (unknown name or not finite)."""
        if not self.vehicles[j].set_param(name, value):
            return False
        if name == "MC_ROLL_P":  # the attitude loop's gain lives in the plant
            self.plant.set_vehicle_param(j, mc_roll_p=self.vehicles[j].params[name])
        return True

    # -- time -----------------------------------------------------------------------------------
    def advance(self, steps: int) -> None:
        """Run ``steps`` physics steps, the flight stacks before each one that is due. Any split of a
        span into calls gives the same result; between flight-stack updates the plant runs in one call."""
        while steps > 0:
            if self._k % self.px4_every == 0:
                self._update_flight_stacks()
            n = min(steps, self.px4_every - self._k % self.px4_every)
            self.plant.advance(n)
            self._k += n
            steps -= n

    def _update_flight_stacks(self) -> None:
        plant, dt_s, t_s = self.plant, self.px4_every * self.plant.dt_s, self.t_s
        for j, model in enumerate(self.vehicles):
            sp = model.update(t_s, dt_s, self.vehicle_state(j), self.landed(j))
            if sp is not None:
                plant.set_setpoint(j, sp)
            else:
                plant.clear_setpoint(j)
