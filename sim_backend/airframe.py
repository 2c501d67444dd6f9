"""A multirotor's rotors as PX4's control allocator sees them, from an airframe file's parameters.

PX4 airframes (e.g. ``etc/init.d-posix/airframes/10016_none_iris``) set the geometry with lines
``param set-default CA_ROTOR_COUNT 4`` and, per rotor i, ``CA_ROTOR{i}_PX``, ``_PY``, ``_PZ`` (position
in FRD, m), ``_KM`` (yaw moment per newton of thrust, m; its sign is the spin direction) and ``_CT``
(the allocator's thrust scale). The file is untrusted: every value is checked, and a missing or odd
one is a ``ValueError`` naming the parameter. ``_PZ`` defaults to 0 and ``_CT`` to 6.5 (PX4's
defaults); ``_PX``, ``_PY`` and ``_KM`` must be set. Rotor axes are PX4's fixed upwards axis.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

ROTORS_MAX = 8  # PX4's ActuatorEffectivenessRotors::NUM_ROTORS_MAX
POSITION_MAX_M = 10.0  # a rotor farther than this from the centre of mass is not a multirotor's
KM_MAX_M = 1.0
DEFAULTS = {"PZ": 0.0, "CT": 6.5}
_LINE = re.compile(r"^\s*param\s+set-default\s+(CA_ROTOR\w*)\s+(\S+)\s*(?:#.*)?$")


@dataclass(frozen=True)
class Rotor:
    p_FRD_m: tuple[float, float, float]
    km_m: float  # CA_ROTOR{i}_KM: yaw moment = -km T axis
    ct: float  # CA_ROTOR{i}_CT: the allocator's scale (the physics uses thrust_max_N instead)


@dataclass(frozen=True)
class RotorGeometry:
    rotors: tuple[Rotor, ...]


def parse_airframe(text: str, source: str = "airframe") -> RotorGeometry:
    """The rotors set by ``param set-default CA_ROTOR*`` lines of an airframe file's ``text``. A name set
    twice takes its last value, as PX4's startup script would."""
    values: dict[str, str] = {}
    for line in text.splitlines():
        match = _LINE.match(line)
        if match:
            values[match.group(1)] = match.group(2)

    def number(name: str, default: float | None = None) -> float:
        raw = values.get(name)
        if raw is None:
            if default is None:
                raise ValueError(f"{source}: {name} is not set")
            return default
        try:
            value = float(raw)
        except ValueError:
            raise ValueError(f"{source}: {name} = {raw!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"{source}: {name} = {raw!r} is not finite")
        return value

    count = number("CA_ROTOR_COUNT")
    if count != int(count) or not 1 <= count <= ROTORS_MAX:
        raise ValueError(f"{source}: CA_ROTOR_COUNT = {values['CA_ROTOR_COUNT']!r} is not a count 1..{ROTORS_MAX}")
    rotors = []
    for i in range(int(count)):
        p = tuple(number(f"CA_ROTOR{i}_P{a}", DEFAULTS.get(f"P{a}")) for a in "XYZ")
        for a, v in zip("XYZ", p):
            if abs(v) > POSITION_MAX_M:
                raise ValueError(f"{source}: CA_ROTOR{i}_P{a} = {v} m is farther than {POSITION_MAX_M} m")
        km, ct = number(f"CA_ROTOR{i}_KM"), number(f"CA_ROTOR{i}_CT", DEFAULTS["CT"])
        if abs(km) > KM_MAX_M:
            raise ValueError(f"{source}: CA_ROTOR{i}_KM = {km} is not a moment ratio (|KM| <= {KM_MAX_M} m)")
        if ct <= 0.0:
            raise ValueError(f"{source}: CA_ROTOR{i}_CT = {ct} must be > 0")
        rotors.append(Rotor((p[0], p[1], p[2]), km, ct))
    return RotorGeometry(tuple(rotors))


def read_airframe(path: str | Path) -> RotorGeometry:
    """``parse_airframe`` of the file at ``path`` (the only I/O here)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the airframe ({exc.strerror})") from None
    return parse_airframe(text, str(path))


def unit_torques_Nm(geometry: RotorGeometry, thrust_max_N: float) -> tuple[float, float, float]:
    """The physical roll, pitch and yaw moments (N m) of a unit normalized torque setpoint, as PX4's
    control allocator turns it into rotor commands for this geometry (ControlAllocationPseudoInverse:
    the pseudo-inverse of the effectiveness, roll and pitch columns scaled alike by
    sqrt(max |column|^2 / (n / 2)), yaw by its largest entry) on rotors of ``thrust_max_N`` at u = 1.
    What PX4's rate gains (MC_ROLLRATE_P, ...: normalized torque per rad/s) mean for the body."""
    import numpy as np  # only here: the rest of the module is math alone

    def effectiveness(scale: list[float]) -> np.ndarray:
        cols = []
        for r, k in zip(geometry.rotors, scale):
            px, py, _ = r.p_FRD_m
            cols.append([-py * k, px * k, r.km_m * k, 0.0, 0.0, -k])  # p x a - km a, and a, for a = (0, 0, -1)
        return np.array(cols).T

    n = len(geometry.rotors)
    mix = np.linalg.pinv(effectiveness([r.ct for r in geometry.rotors]))
    rp = math.sqrt(max(mix[:, 0] @ mix[:, 0], mix[:, 1] @ mix[:, 1]) / (n / 2.0))
    yaw = float(mix[:, 2].max())
    physical = effectiveness([thrust_max_N] * n)
    return (
        float((physical @ (mix[:, 0] / rp))[0]),
        float((physical @ (mix[:, 1] / rp))[1]),
        float((physical @ (mix[:, 2] / yaw))[2]),
    )
