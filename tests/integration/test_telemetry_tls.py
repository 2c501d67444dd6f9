"""The session closed as docs/telemetry.md says: mutual TLS on loopback with throwaway certificates,
and the GCS's access control letting operators read but not put; a session without a certificate
is not let in, one with a certificate but no rights puts nothing that reaches a monitor."""

import datetime
import ipaddress
import json
import time

import pytest

zenoh = pytest.importorskip("zenoh")
x509 = pytest.importorskip("cryptography.x509")
from cryptography.hazmat.primitives import hashes, serialization  # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ec  # noqa: E402
from cryptography.x509.oid import NameOID  # noqa: E402

from gcs.config import TelemetryConfig  # noqa: E402
from gcs.core.records import MissionEvent  # noqa: E402
from gcs.telemetry.publisher import TelemetryPublisher  # noqa: E402
from gcs.telemetry.session import zenoh_config  # noqa: E402
from tests.integration.emulator_fixtures import free_tcp_port  # noqa: E402
from tests.integration.test_telemetry_zenoh import Reader  # noqa: E402
from tests.telemetry_fixtures import sample_info, sample_record  # noqa: E402

TLS = "transport/link/tls"


def _name(cn: str):
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path, key, cert) -> None:
    path.with_suffix(".key").write_bytes(
        key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    )
    path.with_suffix(".pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_pki(folder):
    """A CA and certificates signed by it: the GCS (for 127.0.0.1), an operator, and a rogue."""
    now = datetime.datetime.now(datetime.timezone.utc)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder()
        .subject_name(_name("catenary-test-ca"))
        .issuer_name(_name("catenary-test-ca"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(True, False, False, False, False, True, True, False, False), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    _write(folder / "ca", ca_key, ca)
    for cn in ("catenary-gcs", "catenary-emulator", "operator-1", "rogue"):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(_name(cn))
            .issuer_name(ca.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(
                x509.SubjectAlternativeName(
                    [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
                ),
                critical=False,
            )
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256())
        )
        _write(folder / cn, key, cert)


# The GCS's access control, as in docs/telemetry.md: operators subscribe, query the status and watch
# liveliness, and receive; they may put, reply or declare nothing. The emulator puts only its truth.
ACL = {
    "enabled": True,
    "default_permission": "deny",
    "rules": [
        {
            "id": "operators-ask",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": ["catenary/**"],
        },
        {
            "id": "operators-receive",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put", "delete", "reply", "liveliness_token"],
            "key_exprs": ["catenary/**"],
        },
        {
            "id": "truth-put",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put", "liveliness_token"],
            "key_exprs": ["catenary/*/truth/**", "catenary/*/alive/truth"],
        },
        {
            "id": "truth-learn",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["declare_subscriber"],
            "key_exprs": ["catenary/**"],
        },
    ],
    "subjects": [
        {"id": "operators", "cert_common_names": ["operator-1", "operator-2"]},
        {"id": "emulator", "cert_common_names": ["catenary-emulator"]},
    ],
    "policies": [
        {"rules": ["operators-ask", "operators-receive"], "subjects": ["operators"]},
        {"rules": ["truth-put", "truth-learn"], "subjects": ["emulator"]},
    ],
}


def configs(folder, port: int):
    ep = f"tls/127.0.0.1:{port}"
    ca = str(folder / "ca.pem")
    gcs = TelemetryConfig(
        listen=[ep],
        zenoh={
            f"{TLS}/root_ca_certificate": ca,
            f"{TLS}/listen_certificate": str(folder / "catenary-gcs.pem"),
            f"{TLS}/listen_private_key": str(folder / "catenary-gcs.key"),
            f"{TLS}/enable_mtls": True,
            "access_control": ACL,
        },
    )

    def reader(cn: str | None) -> TelemetryConfig:
        keys = {f"{TLS}/root_ca_certificate": ca}
        if cn:
            keys |= {
                f"{TLS}/enable_mtls": True,
                f"{TLS}/connect_certificate": str(folder / f"{cn}.pem"),
                f"{TLS}/connect_private_key": str(folder / f"{cn}.key"),
            }
        return TelemetryConfig(listen=[ep], zenoh=keys)

    return gcs, reader


def test_mutual_tls_and_access_control_keep_a_rogue_out(tmp_path):
    make_pki(tmp_path)
    gcs_cfg, reader = configs(tmp_path, free_tcp_port())
    with TelemetryPublisher(gcs_cfg, sample_info("tls")) as pub:
        monitor = Reader(reader("operator-1"), "tls")
        try:
            assert monitor.until(lambda: monitor.alive.get("alive/gcs"))  # the operator is let in
            # No certificate: the GCS refuses the TLS handshake; a client that cannot connect fails.
            with pytest.raises(zenoh.ZError):
                zenoh.open(zenoh_config(reader(None), "monitor"))
            # A certificate from the CA but no rights: connected, yet what it puts goes nowhere.
            rogue = zenoh.open(zenoh_config(reader("rogue"), "monitor"))
            emulator = zenoh.open(zenoh_config(reader("catenary-emulator"), "truth"))
            try:
                time.sleep(0.5)
                fake = {
                    "schema": 1,
                    "seq": 99,
                    "t_s": 1.0,
                    "wall_s": 1.0,
                    "mission_id": "tls",
                    "kind": "failsafe",
                    "text": "FAKE",
                    "vehicle": 1,
                }
                truth = {"schema": 1, "seq": 1, "t_s": 1.0, "wall_s": 1.0, "kind": "world", "text": "wind"}
                for _ in range(50):
                    rogue.put("catenary/tls/events", json.dumps(fake))
                    rogue.put("catenary/tls/truth/events", json.dumps(fake))
                    emulator.put("catenary/tls/events", json.dumps(fake))  # the emulator: its truth only
                emulator.put("catenary/tls/truth/events", json.dumps(truth))
                time.sleep(0.3)
                pub.on_event(MissionEvent(3.0, "failsafe", "vehicle 2: battery low", 2))
                for k in range(20):
                    pub.on_tick(sample_record(12.5 + 0.01 * k))
                    time.sleep(0.01)
                assert monitor.until(lambda: "box/state" in monitor.samples and "events" in monitor.samples)
                monitor.until(lambda: False, 0.5)
                assert [e["text"] for e in monitor.samples["events"]] == ["vehicle 2: battery low"]
                assert [e["text"] for e in monitor.samples["truth/events"]] == ["wind"]
                assert monitor.status()["mission_id"] == "tls"  # the operator's query is allowed
            finally:
                rogue.close()
                emulator.close()
        finally:
            monitor.close()
