"""`catenary px4 --physics catenary`: four PX4 SITL instances flying the project's plant (HIL).

Adapter (processes, sockets). Order matters: the world's TCP servers listen before PX4 starts (PX4
connects once, as a client); PX4's parameters that must match the plant are set at boot, before its
estimator starts (its startup script sets every PX4_PARAM_<name> in its environment); PX4 becomes
ready ("Ready for takeoff!", EKF2 converged) only while the world feeds it sensors; on stop PX4 is
stopped first, while the world still feeds it (a PX4 waiting for sensors ignores SIGTERM).

A PX4 instance that exits during the run does not stop the world: its vehicle's motors stop and the
rest fly on, which is what a mission's failsafes are tested against. Its exit is logged and reported.
"""

from __future__ import annotations

import asyncio
import logging
import time
from pathlib import Path

from gcs.config import ExperimentConfig
from gcs.flight.px4_sitl import HIL_ENV, Px4Group, SitlError, last_line
from sim_backend.airframe import RotorGeometry, unit_torques_Nm
from sim_backend.hil_world import HilWorld

log = logging.getLogger("catenary.hil")

READY = "PX4 SITL ready"


def px4_params(cfg: ExperimentConfig, geometry: RotorGeometry) -> dict[str, float]:
    """PX4 parameters that make PX4 fly the plant's vehicles as the built-in emulator's model of PX4
    does ([vehicle]: attitude P, rate limits, hover thrust, and the rate loop's P and I, converted to
    PX4's normalized torque through this airframe's allocation: sim_backend.airframe.unit_torques_Nm;
    rate D off, as in the model); EKF2's external-vision setup on mocap, or its GPS noise floors at the
    fix's stated accuracy; then [px4_hil] params, which win."""
    v, h = cfg.vehicle, cfg.px4_hil
    out: dict[str, float] = {}
    if v is not None:
        thrust_max_N = v.mass_kg * cfg.box.gravity_mps2 / (len(geometry.rotors) * v.thr_hover)
        roll_Nm, pitch_Nm, _ = unit_torques_Nm(geometry, thrust_max_N)
        out.update(MC_ROLL_P=v.mc_roll_p, MC_PITCH_P=v.mc_roll_p, MPC_THR_HOVER=v.thr_hover)
        out.update(MC_ROLLRATE_MAX=v.rate_max_deg_s, MC_PITCHRATE_MAX=v.rate_max_deg_s)
        for axis, unit_Nm in (("ROLL", roll_Nm), ("PITCH", pitch_Nm)):
            out[f"MC_{axis}RATE_P"] = v.rate_bandwidth_radps * v.inertia_kgm2 / unit_Nm
            out[f"MC_{axis}RATE_I"] = v.rate_integral_per_s2 * v.inertia_kgm2 / unit_Nm
            out[f"MC_{axis}RATE_D"] = 0.0
    if h.position_source == "gps":
        # EKF2 takes the GPS's stated accuracy, but not below these (defaults 0.5 m, 0.3 m/s: a consumer fix).
        out.update(EKF2_GPS_P_NOISE=h.gps_eph_m, EKF2_GPS_V_NOISE=0.05)
    else:  # PX4's external-vision setup for a mocap lab: vision position, velocity and yaw; no GPS, no mag
        out.update(EKF2_EV_CTRL=15, EKF2_HGT_REF=3, EKF2_GPS_CTRL=0, EKF2_MAG_TYPE=5, EKF2_EV_DELAY=0.0)
        out.update(EKF2_EVP_NOISE=0.005, EKF2_EVV_NOISE=0.02, EKF2_EVA_NOISE=0.01)
    out.update(h.params)
    return out


async def wait_ready(group: Px4Group, world_task: asyncio.Task, timeout_s: float) -> tuple[float, list[int]]:
    """Until every instance logged "Ready for takeoff!" (EKF2 converged, prearm checks passed) or
    ``timeout_s``: (seconds waited, the instances still not ready). Not ready is not an error here:
    the GCS's preflight judges each vehicle's estimator and names the one that fails. SitlError for an
    instance that exited, or the world's own error (e.g. a PX4 that never connected)."""
    t0 = time.monotonic()
    while not all(inst.ready() for inst in group.instances) and time.monotonic() - t0 < timeout_s:
        if world_task.done():
            world_task.result()  # raises the world's error
            raise SitlError("the world stopped before PX4 was ready")
        for inst in group.dead():
            raise SitlError(
                f"PX4 instance {inst.index} exited ({inst.proc.returncode}) before ready; "
                f"{inst.log_path}: {last_line(inst.log_path)}"
            )
        await asyncio.sleep(0.1)
    late = [inst.index for inst in group.instances if not inst.ready()]
    for i in late:
        log.warning("PX4 instance %d not ready after %g s (its estimator?): the GCS's preflight will say", i, timeout_s)
    return time.monotonic() - t0, late


class HilSession:
    """The world and the PX4 group of one `catenary px4 --physics catenary` run."""

    def __init__(self, cfg: ExperimentConfig, world: HilWorld, group: Px4Group):
        self.cfg, self.world, self.group = cfg, world, group
        self.exits: list[dict] = []

    async def run(self, stop: asyncio.Event, on_ready) -> None:
        world, group = self.world, self.group
        await world.open()
        group.start()
        world_task = asyncio.create_task(world.run())
        try:
            elapsed, late = await wait_ready(group, world_task, self.cfg.px4_hil.ready_timeout_s)
            on_ready(elapsed, late)
            seen: set[int] = set()
            while not stop.is_set() and not world_task.done():
                for inst in group.dead():
                    if inst.index not in seen:
                        seen.add(inst.index)
                        self.exits.append({"instance": inst.index, "t_s": world.t_s, "code": inst.proc.returncode})
                        log.warning(
                            "PX4 instance %d exited (%s) at t = %.2f s: its motors stop",
                            inst.index,
                            inst.proc.returncode,
                            world.t_s,
                        )
                try:
                    await asyncio.wait_for(stop.wait(), 0.2)
                except asyncio.TimeoutError:
                    pass
            if world_task.done():
                world_task.result()
        finally:
            # PX4 first, while the world still answers it; then the world.
            await asyncio.to_thread(group.stop, 10.0)
            world.stopped.set()
            if not world_task.done():
                await asyncio.wait({world_task}, timeout=2.0)
            world.close()

    def report(self) -> dict:
        r = self.world.report()
        r["px4"] = {
            "instances": [inst.index for inst in self.group.instances],
            "exits": self.exits,
            "logs": [str(p) for inst in self.group.instances for p in sorted(inst.workdir.glob("log/**/*.ulg"))],
        }
        return r


def hil_group(sitl: Path, out: Path, first: int, params: dict[str, float]) -> Px4Group:
    """The four PX4 instances, ``params`` set at boot (PX4's startup script sets PX4_PARAM_<name>)."""
    env = dict(HIL_ENV) | {f"PX4_PARAM_{name}": f"{value:.9g}" for name, value in params.items()}
    return Px4Group(sitl, out, 4, first, env=env)
