"""Hostile or mistaken inputs through the `catenary` command line: each one is exactly one line on
stderr naming the key or argument, exit code 2, no traceback, and nothing written that looks like a
finished run. Most run in-process through ``gcs.cli.main`` (they fail at validation, before any
socket or process starts); a dozen run as real processes, as a user would meet them."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import main
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config, running_emulator

MISSION = (ROOT / "configs/emulator.toml").read_text()
FULL2 = (ROOT / "configs/full_exp2.toml").read_text()


def edit(old: str, new: str, base: str = MISSION) -> str:
    assert old in base, old
    return base.replace(old, new, 1)


def add(section: str, base: str = MISSION) -> str:
    """A section appended before the first [[runs]] table (TOML tables must come before it)."""
    return edit("[[runs]]", section.strip() + "\n\n[[runs]]", base)


LAUNCH = ("launch", "--lockstep")
EMULATE = ("emulate", "--lockstep", "--duration", "1")
CONNECT = ("connect", "--dry-run")
SIM_FULL = ("simulate", "--plant", "full")
MISSION_SIM = ("simulate", "--plant", "full", "--mission")

# (id, command, config text, what the one line must name)
CONFIGS = [
    ("inf-stiffness", LAUNCH, edit("stiffness_Npm = 2000.0", "stiffness_Npm = inf"), "cables.stiffness_Npm"),
    ("nan-centre", SIM_FULL, edit("center_m = [0.0, 0.0]", "center_m = [nan, 0.0]", FULL2), "trajectory.center_m"),
    ("nan-box-mass", LAUNCH, edit("mass_kg = 0.1\n", "mass_kg = nan\n"), "box.mass_kg"),
    ("delay-not-steps", LAUNCH, edit("delay_s = 0.010", "delay_s = 0.0125"), "gcs.delay_s"),
    ("rate-not-divisor", LAUNCH, edit("control_rate_hz = 100.0", "control_rate_hz = 300.0"), "gcs.control_rate_hz"),
    ("rate-vs-lockstep", LAUNCH, edit("control_rate_hz = 100.0", "control_rate_hz = 50.0"), "lockstep_period_s"),
    ("huge-physics-rate", LAUNCH, edit("physics_rate_hz = 1000.0", "physics_rate_hz = 1e9"), "sim.physics_rate_hz"),
    (
        "onboard-not-divisor",
        LAUNCH,
        edit("onboard_rate_hz = 500.0", "onboard_rate_hz = 300.0"),
        "vehicle.onboard_rate_hz: 300 Hz does not divide",
    ),
    (
        "onboard-too-fast",
        LAUNCH,
        edit("onboard_rate_hz = 500.0", "onboard_rate_hz = 2000.0"),
        "vehicle.onboard_rate_hz",
    ),
    ("inf-stale", LAUNCH, add("[mission]\nstale_s = inf"), "mission.stale_s"),
    ("inf-heartbeat", CONNECT, add("[mission]\nheartbeat_timeout_s = inf"), "mission.heartbeat_timeout_s"),
    ("huge-heartbeat", LAUNCH, add("[mission]\nheartbeat_timeout_s = 1e6"), "mission.heartbeat_timeout_s"),
    ("inf-mission-timeout", LAUNCH, add("[mission]\ntimeout_s = inf"), "mission.timeout_s"),
    ("offboard-loss-100s", LAUNCH, add("[mission]\noffboard_loss_timeout_s = 100.0"), "offboard_loss_timeout_s"),
    ("nan-geofence", LAUNCH, add("[limits]\ngeofence_z_m = [nan, 5.0]"), "limits.geofence_z_m"),
    ("inverted-geofence", CONNECT, add("[limits]\ngeofence_y_m = [5.0, -5.0]"), "limits.geofence_y_m"),
    ("huge-telemetry-rate", LAUNCH, add("[telemetry.rates_hz]\nbox_state = 1e6"), "telemetry.rates_hz.box_state"),
    ("zenoh-inf", LAUNCH, add("[telemetry]\nzenoh = { x = inf }"), "telemetry.zenoh"),
    ("listen-port-99999", LAUNCH, add('[telemetry]\nlisten = ["tcp/127.0.0.1:99999"]'), "telemetry.listen"),
    ("mission-id-slash", LAUNCH, add('[telemetry]\nmission_id = "a/b"'), "telemetry.mission_id"),
    ("port-70000", EMULATE, edit("mocap_send_port = 14570", "mocap_send_port = 70000"), "emulator.mocap_send_port"),
    ("base-plus-3-past-65535", EMULATE, edit("gcs_bind_base = 18570", "gcs_bind_base = 65534"), "gcs_bind_base"),
    ("bind-overlap", EMULATE, edit("gcs_bind_base = 18570", "gcs_bind_base = 14581"), "gcs_bind_base"),
    ("qgc-port-is-bound", LAUNCH, edit("gcs_send_port = 14550", "gcs_send_port = 14541"), "gcs_send_port"),
    ("mocap-ports-overlap", LAUNCH, edit("mocap_bind_port = 14590", "mocap_bind_port = 14570"), "mocap_bind_port"),
    ("inf-lockstep-timeout", EMULATE, edit("lockstep_timeout_s = 0.5", "lockstep_timeout_s = inf"), "lockstep_timeout"),
    ("home-lat-100", EMULATE, edit("home_lat_deg = 47.397742", "home_lat_deg = 100.0"), "emulator.home_lat_deg"),
    (
        "emulator-key-zz",
        EMULATE,
        edit('start = "ground"', 'start = "ground"\nsigning_key_hex = "zz"'),
        "signing_key_hex",
    ),
    ("links-key-2-bytes", CONNECT, add('[links]\nsigning_key_hex = "abcd"'), "links.signing_key_hex"),
    ("inf-fault-latency", EMULATE, add("[[emulator.link_faults]]\nvehicle = 1\nlatency_s = inf"), "latency_s"),
    ("nan-event-time", EMULATE, add('[[emulator.world_events]]\nkind = "wind"\nt_s = nan'), "world_events.0.t_s"),
    ("mocap-url-garbage", LAUNCH, add('[links]\nmocap_url = "garbage"'), "links.mocap_url"),
    ("mocap-url-udpout", LAUNCH, add('[links]\nmocap_url = "udpout:127.0.0.1:5"'), "links.mocap_url"),
    (
        "vehicle-url-bad-host",
        CONNECT,
        add('[links]\nvehicle_urls = ["udpin:a..b:1", "udpin::2", "udpin::3", "udpin::4"]'),
        "vehicle_urls",
    ),
    (
        "vehicle-url-port-0",
        CONNECT,
        add('[links]\nvehicle_urls = ["udpin::0", "udpin::2", "udpin::3", "udpin::4"]'),
        "vehicle_urls",
    ),
    (
        "three-vehicle-urls",
        CONNECT,
        add('[links]\nvehicle_urls = ["udpin::1", "udpin::2", "udpin::3"]'),
        "vehicle_urls",
    ),
    ("duplicate-sysids", LAUNCH, add("[links]\nsysids = [1, 1, 2, 3]"), "sysids"),
    ("typo-key", LAUNCH, edit("delay_s = 0.010", "delay = 0.010"), "gcs.delay: unknown key"),
    ("not-toml", LAUNCH, "experiment = = 3", "not valid TOML"),
    (
        "inertia-step-full",
        SIM_FULL,
        FULL2 + '\n[[events]]\nkind = "inertia_step"\nt_s = 1.0\ninertia_kgm2 = 0.2\n',
        "events.0.kind",
    ),
    ("mission-sim-inf", MISSION_SIM, edit("stiffness_Npm = 2000.0", "stiffness_Npm = inf"), "cables.stiffness_Npm"),
]

# (id, argv after the command's own words; {out}, {tmp}, {cfg}: filled in) and what the line must name
ARGS = [
    ("mission-id-slash", ["launch", "--config", "{cfg}", "--mission-id", "a/b"], "--mission-id"),
    ("mission-id-star", ["emulate", "--config", "{cfg}", "--mission-id", "*"], "--mission-id"),
    ("mission-id-dotdot", ["launch", "--config", "{cfg}", "--mission-id", ".."], "--mission-id"),
    ("instance-40", ["launch", "--config", "{cfg}", "--instance", "40"], "--instance"),
    ("instance-negative", ["connect", "--config", "{cfg}", "--instance", "-1"], "--instance"),
    ("speed-nan", ["emulate", "--config", "{cfg}", "--speed", "nan"], "--speed"),
    ("speed-zero", ["emulate", "--config", "{cfg}", "--speed", "0"], "--speed"),
    ("duration-inf", ["emulate", "--config", "{cfg}", "--duration", "inf"], "--duration"),
    ("experiment-7", ["simulate", "--experiment", "7"], "unknown experiment 7"),
    ("experiment-word", ["simulate", "--experiment", "two"], "--experiment"),
    ("connect-no-config", ["connect"], "--config"),
    ("unknown-option", ["launch", "--bogus"], "--bogus"),
    ("out-under-a-file", ["launch", "--config", "{cfg}", "--out", "{tmp}/afile/out"], "--out"),
    ("out-is-a-file", ["simulate", "--experiment", "1", "--out", "{tmp}/afile"], "--out"),
    ("out-unwritable", ["launch", "--config", "{cfg}", "--out", "/proc/catenary-test/out"], "--out"),
    ("report-missing-folder", ["emulate", "--config", "{cfg}", "--report", "{tmp}/nope/r.json"], "--report"),
    ("record-missing-folder", ["monitor", "--record", "{tmp}/nope/rec.jsonl"], "--record"),
    ("record-is-a-folder", ["monitor", "--record", "{tmp}"], "--record"),
    ("foxglove-port-word", ["monitor", "--foxglove", "--foxglove-port", "http"], "--foxglove-port"),
    ("foxglove-port-70000", ["monitor", "--foxglove", "--foxglove-port", "70000"], "--foxglove-port"),
    ("config-missing", ["launch", "--config", "{tmp}/nope.toml"], "no such config file"),
    ("config-directory", ["launch", "--config", "{tmp}"], "is a directory"),
    ("config-binary", ["emulate", "--config", "{tmp}/binary.toml"], "not a text file"),
    ("instance-past-65535", ["emulate", "--config", "{tmp}/high.toml", "--instance", "39"], "--instance 39"),
    ("px4-box-port", ["px4", "--instances", "0", "--box-pose", "0,1", "--box-port", "70000"], "--box-port"),
    ("px4-box-rate-nan", ["px4", "--instances", "0", "--box-pose", "0,1", "--box-rate", "nan"], "--box-rate"),
]

SUBPROCESS = {  # these also run as real processes (the rest in-process: a process each would be slow)
    "config:inf-stiffness",
    "config:nan-centre",
    "config:emulator-key-zz",
    "config:mocap-url-garbage",
    "config:delay-not-steps",
    "args:mission-id-slash",
    "args:out-under-a-file",
    "args:record-missing-folder",
    "args:config-binary",
    "args:config-directory",
    "args:unknown-option",
}


def setup(tmp_path: Path) -> dict:
    (tmp_path / "afile").write_text("a file, not a folder\n")
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "high.toml").write_text(edit("gcs_bind_base = 18570", "gcs_bind_base = 65000"))
    (tmp_path / "ok.toml").write_text(MISSION)
    return {"tmp": str(tmp_path), "cfg": str(tmp_path / "ok.toml"), "out": str(tmp_path / "out")}


def run_cli(argv: list[str], capsys, subprocess_run: bool) -> tuple[int, list[str], str]:
    """(exit code, non-empty stderr lines, all stderr) of one command line."""
    if subprocess_run:
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", *argv], capture_output=True, text=True, timeout=60, cwd=ROOT
        )
        code, err = proc.returncode, proc.stderr
    else:
        capsys.readouterr()
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own exit
            code = exc.code
        err = capsys.readouterr().err
    return code, [line for line in err.splitlines() if line.strip()], err


def assert_one_line(code, lines, err, names, out: Path):
    assert code == 2, err
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert lines[0].startswith("catenary") and ": error: " in lines[0], lines[0]
    assert names in lines[0], lines[0]
    assert not list(out.rglob("mission.csv")) and not list(out.rglob("summary.json")), list(out.rglob("*"))


@pytest.mark.parametrize("case", CONFIGS, ids=[c[0] for c in CONFIGS])
def test_bad_config_is_one_line(case, tmp_path, capsys):
    name, command, text, names = case
    paths = setup(tmp_path)
    config = tmp_path / "bad.toml"
    config.write_text(text)
    argv = [*command, "--config", str(config)]
    if command[0] != "emulate":
        argv += ["--out", paths["out"]]
    code, lines, err = run_cli(argv, capsys, f"config:{name}" in SUBPROCESS)
    assert_one_line(code, lines, err, names, Path(paths["out"]))


@pytest.mark.parametrize("case", ARGS, ids=[c[0] for c in ARGS])
def test_bad_argument_is_one_line(case, tmp_path, capsys):
    name, argv, names = case
    paths = setup(tmp_path)
    argv = [a.format(**paths) for a in argv]
    code, lines, err = run_cli(argv, capsys, f"args:{name}" in SUBPROCESS)
    assert_one_line(code, lines, err, names, tmp_path)


def test_the_table_is_large_and_mixed():
    assert len(CONFIGS) + len(ARGS) >= 40
    assert len(SUBPROCESS) >= 10
    assert all(key.split(":", 1)[1] in {c[0] for c in (CONFIGS if key[0] == "c" else ARGS)} for key in SUBPROCESS)


def held_udp(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    return s


@pytest.mark.parametrize("which", ["gcs_vehicle_link", "emulator_gcs_link", "zenoh"])
def test_a_taken_port_is_one_line_naming_it_before_anything_starts(which, tmp_path):
    config, ports = emulator_config(tmp_path)
    out = tmp_path / "out"
    if which == "zenoh":
        held = socket.socket()
        port = int(ports["zenoh"].rsplit(":", 1)[1])
        held.bind(("127.0.0.1", port))
        held.listen()
    else:
        port = ports["api_send"] if which == "gcs_vehicle_link" else ports["gcs_bind"] + 2
        held = held_udp(port)
    with held:
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "launch", "--lockstep", "--config", str(config), "--out", str(out)],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert f"port {port} is already in use" in lines[0] and "--instance" in lines[0], lines[0]
    assert not (out / "summary.json").exists() and not (out / "mission.csv").exists()


def test_px4s_usual_ports_are_named_by_owner(tmp_path):
    """14540 held (PX4 SITL beside us, or a MAVSDK script): the line says who usually holds it."""
    try:
        held = held_udp(14540)
    except OSError:
        pytest.skip("14540 is in use on this machine")
    with held:
        code = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "connect", "--config", str(ROOT / "configs/px4_sitl.toml")],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )
    assert code.returncode == 2 and "Traceback" not in code.stderr, code.stderr
    assert "UDP port 14540 is already in use (usually PX4 SITL instance 0's API link, or a MAVSDK" in code.stderr


def test_an_instance_moves_every_port_off_the_taken_ones(tmp_path):
    """A held emulator port stops instance 0; the same config at --instance 1 binds 100 ports up and runs."""
    config, ports = emulator_config(tmp_path)

    def emulate(*extra):
        return subprocess.run(
            [sys.executable, "-m", "gcs.cli", "emulate", "--config", str(config), "--lockstep", "--duration", "0.05"]
            + list(extra),
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )

    with held_udp(ports["api_bind"]):
        refused, moved = emulate(), emulate("--instance", "1")
    assert refused.returncode == 2 and f"port {ports['api_bind']} is already in use" in refused.stderr
    assert moved.returncode == 0, moved.stderr
    assert f"API links bind {ports['api_bind'] + 100}-{ports['api_bind'] + 103}" in moved.stdout


def test_a_wrong_signing_key_is_told_apart_from_silence(tmp_path):
    """Heartbeats signed with another key arrive and fail the check: preflight says so, not "no heartbeat"."""
    config, ports = emulator_config(tmp_path, signing_key_hex="11" * 32)
    urls = ", ".join(f'"udpin:127.0.0.1:{ports["api_send"] + i}"' for i in range(4))
    text = config.read_text().replace(
        "[[runs]]",
        f'[links]\nvehicle_urls = [{urls}]\nmocap_url = "udpin:127.0.0.1:{ports["mocap_send"]}"\n'
        f'signing_key_hex = "{"22" * 32}"\n\n[mission]\nconnect_timeout_s = 2.0\n\n[[runs]]',
        1,
    )
    config.write_text(text)
    with running_emulator(config):
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "connect", "--config", str(config), "--out", str(tmp_path / "out")],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "fail the signature or format check (a different signing_key_hex?)" in proc.stdout, proc.stdout
    assert "no heartbeat" not in proc.stdout, proc.stdout
