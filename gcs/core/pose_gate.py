"""Which box poses may reach the velocity filter and the mission (pure: numbers in, a verdict out).

A pose from the mocap link is untrusted even when it comes from the right sender: one NaN would
leave the alpha-beta filter NaN for good, and a pose stamped in the future would move the mission
along the references. ``PoseGate.check`` accepts a pose or names why not, and counts each reason.
Every check is against the last *accepted* pose, so a refused one changes nothing but a counter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

REASONS = (
    "non_finite",  # a NaN or infinite stamp, position or quaternion component
    "quaternion_norm",  # not a rotation: |q| far from 1
    "stamp_not_increasing",  # not after the last accepted stamp (a replay, a reorder, a reset)
    "stamp_step",  # more than max_step_s after the last accepted stamp (source clock followed)
    "clock_drift",  # the stamp's offset from the local clock moved more than max_clock_drift_s
    "position_jump",  # faster than max_speed_mps from the last accepted position
    "angle_jump",  # faster than max_rate_radps from the last accepted attitude
)


@dataclass(frozen=True)
class PoseGateLimits:
    max_speed_mps: float = 20.0  # the box cannot move faster (the team carries it at < 2 m/s)
    max_rate_radps: float = 20.0  # nor turn faster
    quaternion_norm_tol: float = 0.05
    # Real time: a stamp may move at most this far from the clock offset latched on the first pose.
    max_clock_drift_s: float = 0.5
    # The latched offset follows accepted poses by at most this many seconds per local second, so a
    # source clock running a little slow (an emulator behind real time) is followed, a jump is not.
    clock_slew: float = 0.05
    # Lockstep (``follow_source_clock``): a stamp may advance at most this far from the last accepted.
    max_step_s: float = 1.0


class PoseGate:
    """Accepts or refuses each pose; ``counts`` says how many were refused for each reason."""

    def __init__(self, limits: PoseGateLimits = PoseGateLimits(), follow_source_clock: bool = False):
        self.limits = limits
        # True in lockstep: the source's simulated time runs ahead of the local clock by design, so
        # stamps are bounded step by step instead of against the local clock.
        self.follow_source_clock = follow_source_clock
        self.accepted = 0
        self.counts = dict.fromkeys(REASONS, 0)
        self._last: tuple[float, float, tuple[float, float, float], tuple[float, float, float, float]] | None = None
        self._offset_s: float | None = None  # stamp - local clock, latched on the first accepted pose

    def check(self, stamp_s: float, local_s: float, p_m: Sequence[float], q: Sequence[float]) -> str | None:
        """None if the pose (stamp, s; local monotonic clock at reception, s; position, m; attitude
        quaternion w, x, y, z) is accepted, else the reason (one of ``REASONS``), counted."""
        why = self._why(stamp_s, local_s, p_m, q)
        if why is None:
            self.accepted += 1
        else:
            self.counts[why] += 1
        return why

    def _why(self, stamp_s: float, local_s: float, p_m: Sequence[float], q: Sequence[float]) -> str | None:
        lim = self.limits
        values = (stamp_s, *p_m, *q)
        if len(p_m) != 3 or len(q) != 4 or not all(math.isfinite(v) for v in values):
            return "non_finite"
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > lim.quaternion_norm_tol:
            return "quaternion_norm"
        p = (float(p_m[0]), float(p_m[1]), float(p_m[2]))
        qn = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
        offset = stamp_s - local_s
        if self._last is None:
            self._last, self._offset_s = (stamp_s, local_s, p, qn), offset
            return None
        t0, local0, p0, q0 = self._last
        dt = stamp_s - t0
        if not dt > 0.0:
            return "stamp_not_increasing"
        if self.follow_source_clock:
            if dt > lim.max_step_s:
                return "stamp_step"
        else:
            assert self._offset_s is not None
            if abs(offset - self._offset_s) > lim.max_clock_drift_s:
                return "clock_drift"
        if math.dist(p, p0) > lim.max_speed_mps * dt:
            return "position_jump"
        dot = min(1.0, abs(sum(a * b for a, b in zip(qn, q0))))
        if 2.0 * math.acos(dot) > lim.max_rate_radps * dt:
            return "angle_jump"
        if not self.follow_source_clock and self._offset_s is not None:
            slew = lim.clock_slew * max(0.0, local_s - local0)
            self._offset_s += max(-slew, min(slew, offset - self._offset_s))
        self._last = (stamp_s, local_s, p, qn)
        return None
