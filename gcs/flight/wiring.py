"""From a validated config to the runtime's collaborators: links, box source, settings.

The one place that knows how TOML sections map onto runtime objects, shared by `launch`
(against the emulator) and `connect` (against real PX4 vehicles).
"""

from __future__ import annotations

import math
from pathlib import Path

from gcs.flight.box_source import MocapBoxSource
from gcs.config import ConfigError, EmulatorConfig, ExperimentConfig
from gcs.experiments import cones_of
from gcs.core.mission import MissionTiming
from gcs.flight.runtime import Limits, RuntimeSettings
from vehicle_bridge.link import VehicleLink
from vehicle_bridge.urls import parse_url


def runtime_settings(cfg: ExperimentConfig, *, send_setpoints: bool = True, arm: bool = True) -> RuntimeSettings:
    m, lim = cfg.mission, cfg.limits
    timing = MissionTiming(
        stream_s=m.stream_s, slack_s=m.slack_s, ramp_s=m.ramp_s, lift_height_m=m.lift_height_m, lift_s=m.lift_s,
        transfer_s=m.transfer_s, track_s=m.track_s or cfg.sim.duration_s, return_s=m.return_s,
        set_down_s=m.set_down_s, release_s=m.release_s, slack_tension_fraction=m.slack_tension_fraction)
    limits = Limits(tuple(lim.geofence_y_m), tuple(lim.geofence_z_m), lim.thrust_max_norm, math.radians(lim.tilt_max_deg))
    return RuntimeSettings(
        cones=cones_of(cfg), rate_hz=cfg.gcs.control_rate_hz if cfg.gcs else 100.0, timing=timing, limits=limits,
        stale_s=m.stale_s, heartbeat_timeout_s=m.heartbeat_timeout_s, infeasible_ticks=m.infeasible_ticks,
        cone_margin_rad=math.radians(m.cone_margin_deg), cone_ticks=m.cone_ticks,
        deviation_m=m.deviation_m, deviation_ticks=m.deviation_ticks, descent_speed_mps=m.descent_speed_mps,
        offboard_loss_action=m.offboard_loss_action, offboard_loss_timeout_s=m.offboard_loss_timeout_s,
        min_battery_pct=m.min_battery_pct,
        connect_timeout_s=m.connect_timeout_s, timeout_s=m.timeout_s, send_setpoints=send_setpoints, arm=arm)


def signing_key(cfg: ExperimentConfig) -> bytes | None:
    hexkey = cfg.links.signing_key_hex or (cfg.emulator.signing_key_hex if cfg.emulator else None)
    return bytes.fromhex(hexkey) if hexkey else None


def vehicle_urls(cfg: ExperimentConfig) -> list[str]:
    if cfg.links.vehicle_urls is not None:
        return list(cfg.links.vehicle_urls)
    e = cfg.emulator or EmulatorConfig()
    return [f"udpin:{e.host}:{e.api_send_base + i}" for i in range(4)]


def make_links(cfg: ExperimentConfig, tlog_dir: Path | None) -> list[VehicleLink]:
    """One link per vehicle with the configured backend; a .tlog each in ``tlog_dir`` (pymavlink only)."""
    key, lk = signing_key(cfg), cfg.links
    links: list[VehicleLink] = []
    for n, (url, sysid) in enumerate(zip(vehicle_urls(cfg), lk.sysids), start=1):
        tlog = tlog_dir / f"vehicle{n}.tlog" if tlog_dir is not None else None
        if lk.backend == "mavsdk":
            from vehicle_bridge.mavsdk_link import MavsdkLink as Link
        else:
            from vehicle_bridge.mavlink_link import MavlinkLink as Link
        try:
            links.append(Link(url, sysid=sysid, gcs_sysid=lk.gcs_sysid, key=key, tlog_path=tlog))
        except ValueError as exc:  # a URL, or something the backend cannot do (MAVSDK: signing)
            raise ConfigError(f"links: {exc}") from None
    return links


def make_box_source(cfg: ExperimentConfig) -> MocapBoxSource:
    lk = cfg.links
    if lk.mocap_url is None:
        e = cfg.emulator or EmulatorConfig()
        return MocapBoxSource(e.host, e.mocap_send_port, lk.mocap_sysid)
    u = parse_url(lk.mocap_url)
    if u.kind != "udpin":
        raise ValueError(f"links.mocap_url: only udpin:HOST:PORT is supported for the box pose, got {lk.mocap_url!r}")
    return MocapBoxSource(u.host, u.port, lk.mocap_sysid)
