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
