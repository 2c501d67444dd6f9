"""Config validation: a bad file is one clear error naming the key."""

import pytest

from gcs.config import ConfigError, load_config
from tests.conftest import ROOT

EXP2 = (ROOT / "configs/paper_exp2.toml").read_text()


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_paper_configs_load(n):
    cfg = load_config(ROOT / f"configs/paper_exp{n}.toml")
    assert cfg.experiment == n
    assert cfg.box.p1_B_m == (0.5, 0.9)


@pytest.mark.parametrize(
    "old, new, names",
    [
        ("mass_kg = 0.1\ninertia_kgm2 = 0.1\nwidth_m", "mass_kg = -0.1\ninertia_kgm2 = 0.1\nwidth_m", "box.mass_kg"),
        ("kp_Npm = 4.0", "kp_nmp = 4.0", "pd.kp_nmp"),
        ("kv_Nspm = 2.0\n", "", "pd.kv_Nspm"),
        ("cable1_deg = [115.0, 165.0]", "cable1_deg = [0.0, 190.0]", "cones.cable1_deg"),
        ('allocator = "qp"', 'allocator = "magic"', "runs.0.allocator"),
        ("eps = 1e-7", "eps = 1e-3", "allocation.eps"),
    ],
)
def test_bad_values_name_the_key(tmp_path, old, new, names):
    assert old in EXP2
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, EXP2.replace(old, new, 1)))
    msg = str(err.value)
    assert names in msg and "\n" not in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write(tmp_path, "experiment = = 2"))


def test_unknown_trajectory_kind_is_rejected(tmp_path):
    with pytest.raises(ConfigError, match="trajectory"):
        load_config(write(tmp_path, EXP2.replace('kind = "circle"', 'kind = "spiral"')))


def test_mission_log_columns_are_documented():
    from gcs.core.records import RUN_COLUMNS

    doc = (ROOT / "docs/mission.md").read_text()
    for column in RUN_COLUMNS:
        assert f"`{column}`" in doc or f"`v<n>_{column.split('_', 1)[1]}`" in doc, column


MISSION = (ROOT / "configs/emulator.toml").read_text()


def test_every_shipped_config_loads():
    for path in sorted((ROOT / "configs").glob("*.toml")):
        load_config(path)


@pytest.mark.parametrize(
    "old, new, line",
    [
        # Each failsafe's timeout bounded: inf would switch it off without a word.
        ("[[runs]]", "[mission]\nstale_s = inf\n[[runs]]", "mission.stale_s: Input should be a finite number"),
        (
            "[[runs]]",
            "[mission]\nheartbeat_timeout_s = 60.0\n[[runs]]",
            "mission.heartbeat_timeout_s: Input should be less than or equal to 30",
        ),
        (
            "[[runs]]",
            "[mission]\nestimator_loss_s = 0\n[[runs]]",
            "mission.estimator_loss_s: Input should be greater than 0",
        ),
        # Values that validated and then crashed the plant: refused, saying why.
        (
            "delay_s = 0.010",
            "delay_s = 0.0125",
            "gcs.delay_s: 0.0125 s is not a whole number of physics steps (0.001 s at sim.physics_rate_hz 1000)",
        ),
        ("control_rate_hz = 100.0", "control_rate_hz = 300.0", "gcs.control_rate_hz: 300 Hz does not divide"),
        (
            'start = "ground"',
            'start = "ground"\nsigning_key_hex = "zz"',
            "emulator.signing_key_hex: must be 64 hex digits (a 32-byte key), got 2 characters",
        ),
        (
            "gcs_bind_base = 18570",
            "gcs_bind_base = 14583",
            "emulator.gcs_bind_base + 0: port 14583 is also emulator.api_bind_base + 3",
        ),
        ("[[runs]]", "[limits]\ngeofence_y_m = [1.0, 1.0]\n[[runs]]", "limits.geofence_y_m: geofence_y_m [1, 1] must"),
    ],
)
def test_refusals_are_one_line_naming_the_key(tmp_path, old, new, line):
    assert old in MISSION
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, MISSION.replace(old, new, 1)))
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'c.toml'}: {line}") and "\n" not in msg, msg


def test_a_key_of_64_hex_digits_and_a_realisable_delay_are_accepted(tmp_path):
    key = "0123456789abcdef" * 4
    text = MISSION.replace("delay_s = 0.010", "delay_s = 0.013").replace(
        "[[runs]]", f'[links]\nsigning_key_hex = "{key}"\n[[runs]]', 1
    )
    cfg = load_config(write(tmp_path, text))
    assert cfg.links.signing_key_hex == key and cfg.gcs.delay_s == 0.013


def test_lockstep_needs_the_gcs_period(tmp_path):
    """Lockstep advances one period per setpoint: only --lockstep needs it to be the GCS's period."""
    cfg = load_config(write(tmp_path, MISSION.replace("control_rate_hz = 100.0", "control_rate_hz = 250.0", 1)))
    assert cfg.lockstep_problem().startswith("emulator.lockstep_period_s: 0.01 s must be the GCS's control period")
    assert load_config(ROOT / "configs/emulator.toml").lockstep_problem() is None
