"""The plant's four vehicles flown by four rigid bodies (sim_backend/quadrotor.py): the physics step of
the PX4-in-the-loop path. Pure: no I/O, time is the plant's.

One step: each body advances its rotors and attitude by the plant's dt (held by the ground if the
plant's last step found its gear in contact), writes its thrust and axis into the plant, and the
plant advances one step with them held. The caller sets rotor commands whenever they arrive (PX4's
HIL_ACTUATOR_CONTROLS, every 4 ms) and runs ``advance(n)`` physics steps (1 kHz) in between.
"""

from __future__ import annotations

from collections.abc import Sequence

from gcs.core.frames import planar_angle_to_q_ned_frd
from sim_backend.airframe import RotorGeometry
from sim_backend.plant import Plant
from sim_backend.quadrotor import QuadrotorBody, QuadrotorParams


class QuadrotorTeam:
    def __init__(self, plant: Plant, bodies: Sequence[QuadrotorBody]):
        if len(bodies) != 4:
            raise ValueError(f"{len(bodies)} bodies for the plant's four vehicles")
        self.plant, self.bodies = plant, list(bodies)
        for j, body in enumerate(self.bodies):
            plant.fly_externally(j)
            plant.set_thrust(j, body.thrust_N, body.b3_W, body.roll_rate_radps())

    @classmethod
    def of_plant(cls, plant: Plant, geometry: RotorGeometry, **params) -> QuadrotorTeam:
        """Bodies with each vehicle's mass, inertia, hover thrust and motor lag, level in pitch and yaw at
        the plant's planar tilt, their rotors sharing the plant's present force; ``params`` go to
        every QuadrotorParams (e.g. ``rot_drag_Nms``)."""
        bodies = []
        for j, vp in enumerate(plant.params.vehicles):
            qp = QuadrotorParams(
                vp.mass_kg, vp.inertia_kgm2, vp.thr_hover, vp.motor_tau_s, plant.params.gravity_mps2, geometry, **params
            )
            _, _, phi, _, _, _, force_N, _ = plant.state.vehicles[j]
            n = len(geometry.rotors)
            bodies.append(QuadrotorBody(qp, planar_angle_to_q_ned_frd(phi), rotor_thrust_N=[force_N / n] * n))
        return cls(plant, bodies)

    def set_commands(self, vehicle: int, u: Sequence[float]) -> None:
        """Vehicle ``vehicle``'s normalized rotor commands, held until the next call."""
        self.bodies[vehicle].set_commands(u)

    def step(self) -> None:
        plant, dt = self.plant, self.plant.dt_s
        for j, body in enumerate(self.bodies):
            body.step(dt, plant.gear_normal_N(j) > 0.0)
            plant.set_thrust(j, body.thrust_N, body.b3_W, body.roll_rate_radps())
        plant.step()

    def advance(self, steps: int) -> None:
        """``steps`` physics steps with the commands held (e.g. 4 at 1 kHz between PX4's updates)."""
        for _ in range(steps):
            self.step()
