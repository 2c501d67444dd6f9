"""From a validated config to the flight runtime's collaborators: links, box source, flight settings.

Shared by `launch` (against the emulator) and `connect` (against real PX4 vehicles); the core's
objects come from gcs.build.
"""

from __future__ import annotations

from pathlib import Path

from gcs.build import control_rate_hz
from gcs.config import ConfigError, EmulatorConfig, ExperimentConfig
from gcs.flight.box_source import MocapBoxSource
from gcs.flight.runtime import FlightSettings
from vehicle_bridge.link import VehicleLink
from vehicle_bridge.urls import parse_url


def flight_settings(cfg: ExperimentConfig, *, send_setpoints: bool = True) -> FlightSettings:
    m = cfg.mission
    return FlightSettings(
        rate_hz=control_rate_hz(cfg),
        stale_s=m.stale_s,
        connect_timeout_s=m.connect_timeout_s,
        min_battery_pct=m.min_battery_pct,
        offboard_loss_action=m.offboard_loss_action,
        offboard_loss_timeout_s=m.offboard_loss_timeout_s,
        send_setpoints=send_setpoints,
        geofence=(tuple(cfg.limits.geofence_y_m), tuple(cfg.limits.geofence_z_m)),
        vehicle_ground_z_m=cfg.links.vehicle_ground_z_m,
        world_origin_lla=cfg.links.world_origin_lla,
    )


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


def box_url(cfg: ExperimentConfig) -> str:
    """Where the box pose arrives: [links] mocap_url, else the emulator's mocap port."""
    e = cfg.emulator or EmulatorConfig()
    return cfg.links.mocap_url or f"udpin:{e.host}:{e.mocap_send_port}"


def make_box_source(cfg: ExperimentConfig, tlog_dir: Path | None = None) -> MocapBoxSource:
    """The box pose's listener: signed with the links' key when one is set (the emulator signs its mocap
    link); the accepted poses also in ``tlog_dir``/box.tlog."""
    lk, key = cfg.links, signing_key(cfg)
    u = parse_url(box_url(cfg))
    if u.kind != "udpin":
        raise ValueError(f"links.mocap_url: only udpin:HOST:PORT is supported for the box pose, got {lk.mocap_url!r}")
    tlog = tlog_dir / "box.tlog" if tlog_dir is not None else None
    return MocapBoxSource(u.host, u.port, lk.mocap_sysid, key=key, tlog_path=tlog)
