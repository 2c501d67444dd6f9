"""--instance N: every port shifted, no two instances (nor PX4 SITL) sharing one; a taken port named."""

import socket

import pytest

from gcs.config import ConfigError, load_config
from gcs.ports import MAX_INSTANCE, PortError, at_instance, check_free, emulator_binds, gcs_binds, owner
from tests.conftest import ROOT

CFG = load_config(ROOT / "configs/emulator.toml")


def ports_of(n: int) -> set[int]:
    """Every UDP port instance n binds (GCS and emulator) or sends to (QGroundControl's)."""
    cfg = at_instance(CFG, n)
    return {b.port for b in gcs_binds(cfg) + emulator_binds(cfg) if b.proto == "udp"} | {cfg.emulator.gcs_send_port}


def px4_sitl_ports(i: int) -> set[int]:
    """PX4 v1.16 SITL instance i (etc/init.d-posix/px4-rc.mavlink): offboard, GCS, payload and gimbal links."""
    return {14540 + i, 14580 + i, 18570 + i, 14550, 14030 + i, 14280 + i, 13030 + i, 13280 + i}


def test_instance_zero_is_the_config_and_its_ports_are_px4s():
    assert at_instance(CFG, 0) is CFG
    assert ports_of(0) == {14540, 14541, 14542, 14543, 14550, 14570, 14580, 14581, 14582, 14583, 14590} | {
        18570,
        18571,
        18572,
        18573,
    }


def test_instances_never_share_a_port_with_each_other_or_with_px4_sitl():
    sets = {n: ports_of(n) for n in range(MAX_INSTANCE + 1)}
    assert all(len(s) == 15 for s in sets.values())  # 4 + 4 + 4 vehicle ports, 2 box pose, QGC
    for a in sets:
        for b in sets:
            if a < b:
                assert not sets[a] & sets[b], (a, b, sets[a] & sets[b])
    px4 = set().union(*(px4_sitl_ports(i) for i in range(60)))
    for n in range(1, MAX_INSTANCE + 1):
        assert not sets[n] & px4, (n, sets[n] & px4)


def test_instance_shifts_urls_and_the_telemetry_listen_endpoint():
    cfg = at_instance(CFG, 2)
    assert [b.port for b in gcs_binds(cfg)] == [14740, 14741, 14742, 14743, 14770, 7647]
    assert cfg.telemetry.listen == ["tcp/127.0.0.1:7647"]
    assert (cfg.emulator.api_bind_base, cfg.emulator.mocap_send_port) == (14780, 14770)
    assert cfg.links.vehicle_urls is None  # still the emulator's: `connect` still asks for real ones
    sitl = at_instance(load_config(ROOT / "configs/px4_sitl.toml"), 1)
    assert sitl.links.vehicle_urls == [f"udpin:127.0.0.1:{14640 + i}" for i in range(4)]
    assert sitl.links.mocap_url == "udpin:127.0.0.1:14670"


def test_instance_that_pushes_a_port_past_65535_names_the_option(tmp_path):
    text = (ROOT / "configs/emulator.toml").read_text().replace("gcs_bind_base = 18570", "gcs_bind_base = 65000")
    (tmp_path / "c.toml").write_text(text)
    with pytest.raises(ConfigError, match=r"^--instance 39: emulator.gcs_bind_base"):
        at_instance(load_config(tmp_path / "c.toml"), 39)


def test_a_taken_port_is_named_with_its_key_and_owner():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        cfg = CFG.model_validate(
            {**CFG.model_dump(), "emulator": {**CFG.emulator.model_dump(), "mocap_bind_port": port}}
        )
        with pytest.raises(PortError, match=rf"^emulator.mocap_bind_port: UDP port {port} is already in use"):
            check_free(emulator_binds(cfg))
    assert "MAVSDK" in owner(14540) and "PX4 SITL instance 0" in owner(14540)
    assert owner(14582) == owner(18572) == "PX4 SITL instance 2"
    assert owner(14550) == "QGroundControl" and "zenohd" in owner(7447)
