"""The plant flown by real PX4: four PX4 SITL instances on MAVLink's HIL interface, the box on mocap.

Adapter (sockets, clocks). The physics is the built-in emulator's plant (sim_backend/plant.py) with
every vehicle flown externally by a rigid body driven by PX4's rotor commands
(sim_backend/quadrotor_team.py); the sensors are sim_backend/hil_sensors.py; each PX4 is one
sim_backend/hil_link.py. The box pose goes out as ATT_POS_MOCAP on the emulator's mocap ports, so the
GCS cannot tell this world from the built-in emulator's except by what flies the vehicles.

Lockstep with PX4: time starts once every PX4 connected. Each IMU period (4 ms at 250 Hz) every PX4
gets one HIL_SENSOR stamped with the plant's time (and HIL_GPS, magnetometer and barometer fields at
their rates); the world waits for each live PX4's HIL_ACTUATOR_CONTROLS (PX4's clock cannot move
until its sensors arrive, so its answer is for exactly that sample), then steps the plant through
the period with those commands. The whole is paced to the wall clock times ``speed`` (the GCS flies
in real time beside it); a starved machine runs it slower, never in bursts.

Faults: a PX4 that closes its link (killed) leaves its vehicle with stopped motors, as an ESC that
loses its controller; one that does not answer within ``actuator_timeout_s`` keeps its last
commands for that period (counted). World events as in the emulator, and ``gps_loss``.
"""

from __future__ import annotations

import asyncio
import logging
import random
from pathlib import Path

from gcs.config import EmulatorConfig, ExperimentConfig, Px4HilConfig, with_gust_ends
from gcs.core.frames import w_to_ned
from gcs.core.geodesy import GeoPoint, displaced
from sim_backend import hil_sensors as hs
from sim_backend.airframe import read_airframe
from sim_backend.emulator import Link, LinkFaults, RateLimitedLog, plant_account, send_box_pose
from sim_backend.hil_link import HilLink
from sim_backend.plant import Plant
from sim_backend.quadrotor_team import QuadrotorTeam

log = logging.getLogger("catenary.hil")


def airframe_path(sitl: Path, airframe: str) -> Path:
    return sitl / "etc" / "init.d-posix" / "airframes" / airframe


class HilWorld:
    """The plant, four rigid bodies, four PX4 links, their sensors and the mocap link."""

    def __init__(self, cfg: ExperimentConfig, plant: Plant, sitl: Path, first_instance: int = 0, truth=None):
        self.cfg, self.plant, self.truth, self.first = cfg, plant, truth, first_instance
        self.hcfg: Px4HilConfig = cfg.px4_hil
        self.ecfg: EmulatorConfig = cfg.emulator or EmulatorConfig()
        self.team = QuadrotorTeam.of_plant(plant, read_airframe(airframe_path(sitl, self.hcfg.airframe)))
        h, e = self.hcfg, self.ecfg
        self.links = [HilLink(j, e.host, h.tcp_port_base + first_instance + j) for j in range(4)]
        home = GeoPoint(e.home_lat_deg, e.home_lon_deg, e.home_alt_m)
        field = hs.MagneticField(h.mag_strength_gauss, h.mag_inclination_deg, h.mag_declination_deg)
        noise = hs.SensorNoise().scaled(h.noise_scale)
        g = plant.params.gravity_mps2
        self.home = home
        self.sensors = [hs.VehicleSensors(home, field, noise, g, h.seed * 4 + j, h.gps_eph_m) for j in range(4)]
        key = bytes.fromhex(e.signing_key_hex) if e.signing_key_hex else None
        self.rng = random.Random(h.seed)  # what the mocap Link's (unused) fault model draws from
        self.badlog = RateLimitedLog()
        self.world = Link(self, "mocap", e.mocap_sysid, 1, (e.host, e.mocap_send_port), None, LinkFaults(), key)
        self.imu_period_s = 1.0 / h.imu_rate_hz
        self.substeps = max(1, round(self.imu_period_s / plant.dt_s))
        self._k = 0  # IMU periods sent
        self._every = {
            name: max(1, round(h.imu_rate_hz / rate))
            for name, rate in (("mag", h.mag_rate_hz), ("baro", h.baro_rate_hz), ("gps", h.gps_rate_hz))
        }
        self._every["truth"] = max(1, round(h.imu_rate_hz / h.truth_rate_hz))
        self._every["mocap"] = max(1, round(h.imu_rate_hz / h.mocap_rate_hz))
        self.noise = noise
        self._mocap_next = 0.0
        self._world_hb_next = 0.0
        self._pending = with_gust_ends(e.world_events)  # in time order, each gust ending
        self.gps_lost = [False] * 4
        self.motors_lost = [False] * 4
        self._closed_seen = [False] * 4
        self.stopped = asyncio.Event()
        self.behind_s = 0.0
        self.events: list[tuple[float, str]] = []

    # -- what the mocap Link asks of its owner ------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.plant.state.t_s

    def on_message(self, link, msg) -> None:  # nothing the GCS says to the mocap bridge is for us
        pass

    # -- one IMU period ---------------------------------------------------------------------------
    def _vehicle_truth(self, j: int):
        v = self.plant.vehicle_3d(j)
        body = self.team.bodies[j]
        return v, body.q_NB, body.omega_B_radps, w_to_ned(*v.p_W_m), w_to_ned(*v.v_W_mps), w_to_ned(*v.a_W_mps2)

    def send_sensors(self) -> None:
        """Every PX4's HIL_SENSOR (and what else is due) for the plant's present instant."""
        self._k += 1
        k, every = self._k, self._every
        t_us = round(self.t_s * 1e6) + 1  # PX4 needs time > 0 from the first sample on
        fields = hs.ACCEL_GYRO_BITS
        fields |= hs.MAG_BITS if k % every["mag"] == 0 or k == 1 else 0
        fields |= hs.BARO_BITS if k % every["baro"] == 0 or k == 1 else 0
        for j, link in enumerate(self.links):
            if link.closed:
                continue
            _, q, w, p, vel, acc = self._vehicle_truth(j)
            link.send_sensor(t_us, self.sensors[j].imu(q, w, p, acc), fields)
            if k % every["gps"] == 0 and not self.gps_lost[j]:
                link.send_gps(t_us, self.sensors[j].gps(p, vel))
            if self.hcfg.position_source == "mocap" and k % every["mocap"] == 0:
                mp, mv, mq = self.sensors[j].mocap(p, vel, q)
                n = self.noise
                link.send_odometry(t_us, mp, mq, mv, max(n.mocap_m, 1e-4), max(n.mocap_rad, 1e-4), max(n.gps_mps, 1e-3))
            if k % every["truth"] == 0:
                fix = displaced(self.home, p[0], p[1], -p[2])
                link.send_truth(t_us, q, w, (fix.lat_deg, fix.lon_deg, fix.alt_m), vel, acc)

    async def await_commands(self) -> None:
        """Each live PX4's answer to this period's sensors (or its time-out)."""
        for link in self.links:
            await link.flush()
        # As Gazebo's mavlink_interface: a PX4 that has not answered yet (still booting) is not waited for.
        waiting = [link for link in self.links if not link.closed and link.stats["replies"]]
        if not waiting:
            return
        pending = {asyncio.ensure_future(link.reply.wait()): link for link in waiting}
        done, late = await asyncio.wait(pending, timeout=self.hcfg.actuator_timeout_s)
        for fut in late:
            fut.cancel()
            pending[fut].stats["timeouts"] += 1
            self.badlog.warn("late", f"PX4 instance {pending[fut].index} did not answer its sensors in time")

    def step_period(self) -> None:
        """The plant through one IMU period with the commands that arrived, mocap and events on the way."""
        for j, link in enumerate(self.links):
            if link.closed and not self._closed_seen[j]:
                self._closed_seen[j] = True
                self.events.append(
                    (self.t_s, f"vehicle {j + 1}: PX4 instance {self.first + j} closed its link: motors stop")
                )
            u = (0.0,) * 4 if (link.closed or self.motors_lost[j] or not link.armed) else link.controls
            self.team.set_commands(j, u)
        for _ in range(self.substeps):
            while self._pending and self._pending[0].t_s <= self.t_s:
                self._world_event(self._pending.pop(0))
            self.team.step()
            self._send_mocap()
        if self.truth is not None:
            self.truth.on_step(self.plant)

    def _send_mocap(self) -> None:
        t = self.t_s
        if t + 1e-9 >= self._mocap_next:
            self._mocap_next += 1.0 / self.ecfg.mocap_rate_hz
            send_box_pose(self.world, t, self.plant.state.box)
        if t >= self._world_hb_next:
            self._world_hb_next = t + 1.0
            self.world.send(self.world.mav.heartbeat_encode(18, 8, 0, 0, 4))  # onboard controller, no autopilot

    def _world_event(self, e) -> None:
        t = self.t_s
        if e.kind == "wind":
            self.plant.set_wind(tuple(e.force_W_N))
        elif e.kind == "mass_step":
            self.plant.set_mass(e.mass_kg)
        elif e.kind == "mocap_cut":
            self.world.faults.cut_at_s = t
            self.events.append((t, "mocap stopped"))
        elif e.kind == "gps_loss":
            self.gps_lost[e.vehicle - 1] = True
            self.events.append((t, f"vehicle {e.vehicle} lost GPS"))
        elif e.kind == "motor_loss":
            self.motors_lost[e.vehicle - 1] = True
            self.events.append((t, f"vehicle {e.vehicle} lost its motors"))
        else:  # mode_switch is a pilot's switch on a PX4 we model; real PX4 takes it from its own RC
            self.events.append((t, f"world event {e.kind} does not apply with PX4 in the loop: ignored"))

    # -- the loop ---------------------------------------------------------------------------------
    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        for link in self.links:
            await link.open()
        await loop.create_datagram_endpoint(lambda: self.world, local_addr=(self.ecfg.host, self.ecfg.mocap_bind_port))

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.world.transport is not None:
            self.world.transport.close()

    async def wait_connected(self) -> None:
        """Until every PX4 connected; TimeoutError naming the missing instances."""
        try:
            await asyncio.wait_for(
                asyncio.gather(*(link.connected.wait() for link in self.links)), self.hcfg.connect_timeout_s
            )
        except asyncio.TimeoutError:
            missing = [str(link.port) for link in self.links if not link.connected.is_set()]
            raise TimeoutError(
                f"no PX4 connected to TCP port(s) {', '.join(missing)} within {self.hcfg.connect_timeout_s:g} s"
            ) from None

    async def run(self, duration_s: float | None = None) -> None:
        """Step in lockstep with PX4, paced to the wall clock, until stopped (links already open)."""
        loop = asyncio.get_running_loop()
        await self.wait_connected()
        speed, wall0, t0 = self.hcfg.speed, loop.time(), self.t_s
        while not self.stopped.is_set() and (duration_s is None or self.t_s < duration_s):
            self.send_sensors()
            await self.await_commands()
            self.step_period()
            delay = wall0 + (self.t_s - t0) / speed - loop.time()
            if delay < -0.25:  # starved of CPU: slower than real time rather than in bursts
                wall0 -= delay
                self.behind_s -= delay
                self.badlog.warn("slow", f"fell behind real time (total {self.behind_s:.2f} s so far)")
            elif delay > 0:
                await asyncio.sleep(delay)

    def landed(self, j: int) -> bool:
        v = self.plant.vehicle_3d(j)
        return v.on_ground and abs(v.v_W_mps[2]) < 0.3

    def report(self) -> dict:
        """What really happened, for the run folder: the emulator's report's fields, and PX4's links."""
        st = self.plant.state
        events = [{"t_s": t, "text": text} for t, text in self.plant.events + self.events]
        c = self.plant.box_constraint()
        return {
            **plant_account(self.plant, self.behind_s, events),
            "box_constraint": {
                "max_north_force_N": c.max_north_force_N,
                "max_moment_y_Nm": c.max_moment_y_Nm,
                "max_moment_z_Nm": c.max_moment_z_Nm,
            },
            "vehicles": [
                {
                    "sysid": link.index + 1 + self.first,
                    "armed": link.armed and not link.closed,
                    "mode": "PX4",
                    "landed": self.landed(j),
                    "north_m": self.plant.vehicle_3d(j).p_W_m[0],
                    "y_m": st.vehicles[j][0],
                    "z_m": st.vehicles[j][1],
                    "px4_link": {"port": link.port, "closed": link.closed, **link.stats},
                }
                for j, link in enumerate(self.links)
            ],
        }
