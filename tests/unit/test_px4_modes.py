"""PX4's modes defined once: the custom_mode words, their names, and how (main, sub) pairs map."""

import pytest
from pymavlink import mavutil

from gcs.core.px4_modes import Px4Mode, mode_name


def word(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


@pytest.mark.parametrize(
    "mode, main, sub",
    [
        (Px4Mode.OFFBOARD, 6, 0),
        (Px4Mode.HOLD, 4, 3),
        (Px4Mode.TAKEOFF, 4, 2),
        (Px4Mode.LAND, 4, 6),
        (Px4Mode.POSCTL, 3, 0),
    ],
)
def test_each_mode_round_trips_through_its_custom_mode_word(mode, main, sub):
    assert (mode.main, mode.sub) == (main, sub) and mode.custom_mode == word(main, sub)
    assert Px4Mode.from_custom_mode(mode.custom_mode) is mode and Px4Mode.from_main_sub(main, sub) is mode
    assert mode_name(mode.custom_mode) == mode.name


def test_main_and_sub_agree_with_pymavlinks_px4_mode_table():
    # mavutil's own PX4 table (what MAVProxy shows), as (base_mode, main, sub); HOLD is AUTO.LOITER there.
    names = {
        Px4Mode.OFFBOARD: "OFFBOARD",
        Px4Mode.HOLD: "LOITER",
        Px4Mode.TAKEOFF: "TAKEOFF",
        Px4Mode.LAND: "LAND",
        Px4Mode.POSCTL: "POSCTL",
    }
    assert {mode: mavutil.px4_map[name][1:] for mode, name in names.items()} == {mode: mode.value for mode in Px4Mode}


def test_posctl_and_offboard_match_whatever_their_sub_mode():
    assert Px4Mode.from_main_sub(3, 1) is Px4Mode.POSCTL  # POSCTL.ORBIT
    assert Px4Mode.from_main_sub(6, 7) is Px4Mode.OFFBOARD
    assert mode_name(word(3, 2)) == "POSCTL"


def test_other_modes_are_not_guessed():
    assert Px4Mode.from_main_sub(4, 5) is None  # AUTO.RTL: only the emulator's model turns it into LAND
    assert Px4Mode.from_main_sub(4, 4) is None and Px4Mode.from_custom_mode(word(1, 0)) is None
    assert mode_name(word(4, 5)) == "MODE(4,5)" and mode_name(0) == "MODE(0,0)"
    assert Px4Mode["HOLD"] is Px4Mode.HOLD  # set_mode(name) looks modes up by name
