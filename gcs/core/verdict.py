"""Whether a mission carried the box: judged from what happened to it, never from "no failsafe fired".

``completed`` holds only if the box was lifted clear of the ground by the end of the lift, tracked
its reference within tolerance over the track phase, was set down level where it started, every
vehicle ended landed and disarmed, no failsafe fired, and no cable slipped where that is known
(the emulator's or the plant's truth). Otherwise the causes are listed in mission order and the
first one is named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gcs.core.records import TickRecord
from gcs.core.types import BoxState


@dataclass(frozen=True)
class VerdictSettings:
    lift_clearance_m: float  # above the rest height at the end of the lift
    track_tolerance_m: float  # RMS position error over the track phase
    set_down_tolerance_m: float  # final box height from its rest height
    level_tolerance_rad: float  # final box angle


@dataclass
class MissionFacts:
    """What the mission step saw, accumulated tick by tick (measured, not planned)."""

    ground_z_m: float  # the box's rest height at preflight
    ground_theta_rad: float = 0.0  # the box's angle as it rested before take-off (its bottom may not be level in {B})
    lift_clearance_m: float | None = None  # box height above rest at the end of the lift (None: not reached)
    highest_m: float = -math.inf  # the box's greatest height above its rest height
    track_ticks: int = 0
    track_sq_err_m2: float = 0.0
    track_max_err_m: float = 0.0
    final_box: BoxState | None = None
    final_vehicles: tuple = ()  # the last VehicleInput of each vehicle

    def observe(self, record: TickRecord) -> None:
        self.highest_m = max(self.highest_m, float(record.box.p_W_m[1]) - self.ground_z_m)
        if record.phase == "track":
            err = math.hypot(*(record.box.p_W_m - record.reference.p_W_m))
            self.track_ticks += 1
            self.track_sq_err_m2 += err * err
            self.track_max_err_m = max(self.track_max_err_m, err) if not math.isnan(err) else math.inf

    @property
    def track_rms_m(self) -> float | None:
        return math.sqrt(self.track_sq_err_m2 / self.track_ticks) if self.track_ticks else None


@dataclass(frozen=True)
class Truth:
    """What the plant knows at the end (the emulator's report, or the in-process plant)."""

    box_z_m: float
    box_theta_rad: float
    slips: int
    cables_attached: tuple[bool, ...]
    vehicles_landed: tuple[bool, ...]
    vehicles_armed: tuple[bool, ...]


@dataclass(frozen=True)
class Verdict:
    completed: bool
    cause: str | None  # the first of ``causes``
    causes: tuple[str, ...] = field(default=())


def judge(
    facts: MissionFacts,
    phases: list[tuple[str, float]],
    failsafes: list[str],
    settings: VerdictSettings,
    preflight_problems: list[str] | tuple[str, ...] = (),
    truth: Truth | None = None,
    dry_run: bool = False,
) -> Verdict:
    if preflight_problems:
        return _verdict([f"preflight: {preflight_problems[0]}"])
    if dry_run:  # the setpoints were computed from live state; nothing flew, so nothing was carried
        return _verdict(
            ["dry run: setpoints computed from live state, none sent"] + [f"failsafe: {f}" for f in failsafes[:1]]
        )
    causes: list[str] = []
    names = [name for name, _ in phases]
    lifted = facts.lift_clearance_m
    if lifted is not None and not lifted >= settings.lift_clearance_m:
        causes.append(
            f"box never lifted ({lifted:+.2f} m above its rest height at the end of the lift, "
            f"needed {settings.lift_clearance_m:.2f} m)"
        )
    elif lifted is None and "lift" in names and not facts.highest_m >= settings.lift_clearance_m:
        causes.append(
            f"box never lifted (at most {max(facts.highest_m, 0.0):+.2f} m above its rest height; "
            f"the mission ended before the end of the lift)"
        )
    causes += [f"failsafe: {f}" for f in failsafes[:1]]
    if lifted is None and not causes:
        causes.append("the mission ended before the end of the lift")
    rms = facts.track_rms_m
    if "track" in names and rms is not None and not rms <= settings.track_tolerance_m:
        causes.append(f"tracking error {rms:.3g} m over {settings.track_tolerance_m:g} m (RMS over the track)")
    elif "track" not in names and not causes:
        causes.append("the track phase was never reached")
    causes += _set_down(facts, settings, truth)
    causes += _vehicles(facts, truth)
    if truth is not None:
        if truth.slips:
            causes.append(f"{truth.slips} cable slip{'s' if truth.slips > 1 else ''} (plant truth)")
        elif not all(truth.cables_attached):
            causes.append("a cable came off the box (plant truth)")
    if not names or names[-1] != "done":
        causes.append("the mission did not finish")
    return _verdict(causes)


def _set_down(facts: MissionFacts, settings: VerdictSettings, truth: Truth | None) -> list[str]:
    if truth is not None:
        z, theta, source = truth.box_z_m, truth.box_theta_rad, "plant truth"
    elif facts.final_box is not None:
        z, theta, source = float(facts.final_box.p_W_m[1]), facts.final_box.theta_rad, "measured"
    else:
        return ["no box pose at the end"]
    above = z - facts.ground_z_m
    if not abs(above) <= settings.set_down_tolerance_m:
        return [f"box not set down: {above:+.2f} m from its rest height at the end ({source})"]
    tilt = theta - facts.ground_theta_rad
    if not abs(tilt) <= settings.level_tolerance_rad:
        return [f"box not set down level: {math.degrees(tilt):.1f} deg from its rest angle at the end ({source})"]
    return []


def _vehicles(facts: MissionFacts, truth: Truth | None) -> list[str]:
    out = []
    if truth is not None:
        for n, (landed, armed) in enumerate(zip(truth.vehicles_landed, truth.vehicles_armed), start=1):
            if armed or not landed:
                out.append(f"vehicle {n} {'still armed' if armed else 'not landed'} at the end (plant truth)")
        return out
    for v in facts.final_vehicles:
        if v.armed or v.landed is False:
            out.append(f"vehicle {v.sysid} {'still armed' if v.armed else 'not landed'} at the end")
    return out


def _verdict(causes: list[str]) -> Verdict:
    return Verdict(not causes, causes[0] if causes else None, tuple(causes))
