"""[telemetry]: defaults for one machine, strict validation, and the Zenoh config of each role."""

import json
import re

import pytest

from gcs.config import ConfigError, TelemetryConfig, load_config
from gcs.telemetry.session import default_mission_id, zenoh_config
from tests.conftest import ROOT

EMULATOR = (ROOT / "configs/emulator.toml").read_text()


def get(cfg, key):
    return json.loads(cfg.get_json(key))


def test_default_is_a_peer_on_loopback_7447_without_multicast():
    t = load_config(ROOT / "configs/emulator.toml").telemetry
    c = zenoh_config(t, "gcs")
    assert (get(c, "mode"), get(c, "listen/endpoints"), get(c, "connect/endpoints")) == (
        "peer",
        ["tcp/127.0.0.1:7447"],
        [],
    )
    assert get(c, "scouting/multicast/enabled") is False
    m = zenoh_config(t, "monitor")
    assert (get(m, "mode"), get(m, "listen/endpoints"), get(m, "connect/endpoints")) == (
        "client",
        [],
        ["tcp/127.0.0.1:7447"],
    )
    truth = zenoh_config(t, "truth")
    assert (get(truth, "mode"), get(truth, "listen/endpoints"), get(truth, "connect/endpoints")) == (
        "peer",
        [],
        ["tcp/127.0.0.1:7447"],
    )
    assert get(zenoh_config(t, "monitor", ["tcp/10.0.0.2:7447"]), "connect/endpoints") == ["tcp/10.0.0.2:7447"]


def test_client_mode_joins_the_router_and_passes_tls_settings_through(tmp_path):
    base = tmp_path / "zenoh.json5"
    base.write_text('{ transport: { link: { tls: { root_ca_certificate: "/etc/ca.pem" } } } }')
    t = TelemetryConfig(
        mode="client",
        connect=["tls/router:7447"],
        zenoh_config_file=str(base),
        zenoh={"transport/link/tls/enable_mtls": True, "scouting/gossip/enabled": False},
    )
    for role in ("gcs", "monitor"):
        c = zenoh_config(t, role)
        assert get(c, "mode") == "client" and get(c, "connect/endpoints") == ["tls/router:7447"]
        assert get(c, "listen/endpoints") == []
        assert get(c, "transport/link/tls/root_ca_certificate") == "/etc/ca.pem"
        assert get(c, "transport/link/tls/enable_mtls") is True
        assert get(c, "scouting/gossip/enabled") is False


@pytest.mark.parametrize(
    "section, message",
    [
        ('mode = "client"', "client mode needs connect endpoints"),
        ('mission_id = "a/b"', "telemetry.mission_id"),
        ("[telemetry.rates_hz]\nbox_stat = 10.0", "telemetry.rates_hz.box_stat: unknown key"),
        ("[telemetry.rates_hz]\nwrench = -1.0", "telemetry.rates_hz.wrench"),
    ],
)
def test_bad_telemetry_sections_are_one_line_errors(tmp_path, section, message):
    p = tmp_path / "c.toml"
    p.write_text(EMULATOR + "\n[telemetry]\n" + section + "\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_default_mission_id_is_the_config_stem_and_a_stamp_safe_in_a_key():
    mid = default_mission_id("configs/my exp#1.toml")
    assert re.fullmatch(r"my_exp_1-\d{4}-\d{6}", mid), mid
