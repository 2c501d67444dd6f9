"""The waypoint path and wind events in config: the shipped examples load, and a bad value is one
line naming its key."""

import pytest

from gcs.build import trajectory_of
from gcs.config import ConfigError, load_config, with_gust_ends
from gcs.core.trajectory import Waypoints
from tests.conftest import ROOT

WAYPOINTS = (ROOT / "configs/full_waypoints.toml").read_text()
GUST = (ROOT / "configs/full_gust.toml").read_text()
POINTS = """points = [       # [y_m, z_m, theta_deg]
  [0.0, 2.0, 0.0],
  [1.0, 3.0, 0.0],
  [0.0, 4.2, 5.0],
  [-1.0, 3.0, 0.0],
  [0.0, 2.0, 0.0],
]"""
SPEED = "speed_mps = 1.0"
GUST_EVENT = 'kind = "wind"\nt_s = 10.0\nforce_W_N = [0.3, 0.0]\nduration_s = 2.0'


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_the_shipped_examples_load_and_build():
    path = trajectory_of(load_config(ROOT / "configs/full_waypoints.toml"))
    assert isinstance(path, Waypoints) and len(path.points) == 5 and path.minimize == "snap"
    assert path.times_s[0] == 0.0 and path.floats(0.0)[:2] == (0.0, 2.0)
    gust = load_config(ROOT / "configs/full_gust.toml").events
    assert [(e.kind, e.t_s, e.force_W_N, e.duration_s) for e in gust] == [("wind", 10.0, (0.3, 0.0), 2.0)]


def test_times_given_are_used_as_they_are(tmp_path):
    cfg = load_config(write(tmp_path, WAYPOINTS.replace(SPEED, "times_s = [1.0, 4.0, 8.0, 12.0, 15.0]")))
    assert trajectory_of(cfg).times_s == (1.0, 4.0, 8.0, 12.0, 15.0)


@pytest.mark.parametrize(
    "old, new, key, words",
    [
        (POINTS, "points = [[0.0, 2.0, 0.0]]", "trajectory.points", "at least 2"),
        (POINTS, "points = [[0.0, 2.0, 0.0], [1.0, nan, 0.0]]", "trajectory.points.1.1", "finite"),
        (POINTS, "points = [[0.0, 2.0], [1.0, 3.0]]", "trajectory.points.0.2", "missing"),
        (SPEED, "times_s = [0.0, 1.0, 2.0]", "trajectory.times_s", "3 times for 5 points"),
        (SPEED, "times_s = [0.0, 1.0, 1.0, 2.0, 3.0]", "trajectory.times_s", "strictly increasing"),
        (SPEED, "times_s = [0.0, 1.0, 2.0, 3.0, inf]", "trajectory.times_s.4", "finite"),
        (SPEED, SPEED + "\ntimes_s = [0.0, 1.0, 2.0, 3.0, 4.0]", "trajectory", "one of the two"),
        (SPEED, "", "trajectory", "one of the two"),
        (SPEED, "speed_mps = 0.0", "trajectory.speed_mps", "greater than 0"),
        (SPEED, "speed = 1.0", "trajectory.speed", "unknown key"),
        (SPEED, SPEED + "\nloop = true", "trajectory", "points 4 and 0 are the same"),
        ("[1.0, 3.0, 0.0],", "[0.0, 2.0, 0.0],", "trajectory", "points 0 and 1 are the same"),
        ('minimize = "snap"', 'minimize = "crackle"', "trajectory.minimize", "'snap' or 'jerk'"),
    ],
)
def test_a_bad_waypoint_path_is_one_line_naming_its_key(tmp_path, old, new, key, words):
    assert old in WAYPOINTS
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, WAYPOINTS.replace(old, new, 1)))
    msg = str(err.value)
    assert f": {key}" in msg and words in msg and "\n" not in msg, msg


@pytest.mark.parametrize(
    "new, key, words",
    [
        (GUST_EVENT.replace("duration_s = 2.0", "duration_s = -2.0"), "events.0.duration_s", "greater than 0"),
        (GUST_EVENT.replace("force_W_N = [0.3, 0.0]", "force_W_N = [0.3]"), "events.0.force_W_N.1", "missing"),
        (GUST_EVENT + '\n[[events]]\nkind = "wind"\nt_s = 11.0\nforce_W_N = [0.0, 0.1]', "events", "during the gust"),
    ],
)
def test_a_bad_wind_event_is_one_line_naming_its_key(tmp_path, new, key, words):
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, GUST.replace(GUST_EVENT, new, 1)))
    msg = str(err.value)
    assert f": {key}" in msg and words in msg and "\n" not in msg, msg


def test_a_world_event_other_than_wind_has_no_duration(tmp_path):
    text = (ROOT / "configs/emulator.toml").read_text()
    text += '\n[[emulator.world_events]]\nkind = "mass_step"\nt_s = 3.0\nmass_kg = 0.2\nduration_s = 1.0\n'
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, text))
    assert "emulator.world_events.0: duration_s: only a wind has a duration" in str(err.value)


def test_a_gust_ends_back_at_the_wind_before_it(tmp_path):
    text = GUST.replace(
        GUST_EVENT,
        GUST_EVENT + '\n[[events]]\nkind = "wind"\nt_s = 4.0\nforce_W_N = [0.0, -0.1]'
        '\n[[events]]\nkind = "mass_step"\nt_s = 11.0\nmass_kg = 0.2',
    )
    events = with_gust_ends(load_config(write(tmp_path, text)).events)
    assert [(e.kind, e.t_s, getattr(e, "force_W_N", None)) for e in events] == [
        ("wind", 4.0, (0.0, -0.1)),
        ("wind", 10.0, (0.3, 0.0)),
        ("mass_step", 11.0, None),
        ("wind", 12.0, (0.0, -0.1)),  # the steady wind from 4 s blows again
    ]
