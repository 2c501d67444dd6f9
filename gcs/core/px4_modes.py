"""PX4's flight modes as MAVLink carries them, and the PX4 values pymavlink's generated enums lack.

PX4 puts its mode in HEARTBEAT's ``custom_mode`` word as ``(main << 16) | (sub << 24)``, and
MAV_CMD_DO_SET_MODE asks for one with param2 = main, param3 = sub (px4_custom_mode.h). Pure: the
ground station, its links and the emulator's PX4 model share these definitions.
"""

from __future__ import annotations

import enum

# COMPONENT_ARM_DISARM param2 that makes PX4 disarm even in the air (commander: "force").
PX4_FORCE_DISARM_MAGIC = 21196


class Px4Mode(enum.Enum):
    """The PX4 modes the ground station and the emulator use, as (main, sub) mode numbers."""

    OFFBOARD = (6, 0)
    HOLD = (4, 3)  # AUTO.LOITER
    TAKEOFF = (4, 2)
    LAND = (4, 6)
    POSCTL = (3, 0)

    @property
    def main(self) -> int:
        return self.value[0]

    @property
    def sub(self) -> int:
        return self.value[1]

    @property
    def custom_mode(self) -> int:
        return (self.main << 16) | (self.sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> Px4Mode | None:
        """The mode of a (main, sub) pair; None for modes not listed. POSCTL (3) and OFFBOARD (6) match
        whatever the sub mode: for POSCTL it is a variant (orbit, slow), OFFBOARD has none."""
        try:
            return cls((main, 0 if main in (3, 6) else sub))
        except ValueError:
            return None

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> Px4Mode | None:
        return cls.from_main_sub(*_main_sub(custom_mode))


def _main_sub(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(custom_mode: int) -> str:
    """The mode's name ("OFFBOARD", "HOLD", ...), or "MODE(main,sub)" for one not listed."""
    mode = Px4Mode.from_custom_mode(custom_mode)
    return mode.name if mode is not None else "MODE({},{})".format(*_main_sub(custom_mode))
