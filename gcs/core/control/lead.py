"""Delay and soft attitude loops: how far ahead the GCS aims, and how hard the vehicle layer pulls.

A setpoint computed at tick t_k from a measurement taken at t_k - d reaches the vehicle at t_k + d,
is held for a period T, and PX4's attitude P loop (``MC_ROLL_P`` = P) follows it with a lag of about
1/P. Two consequences, both designed here from the timing alone (no measured signal is differentiated):

- **Lead.** Feedforward aimed at the measurement's own time arrives 2d + T/2 + 1/P late. The GCS keeps
  its feedback on the errors at the measurement's time and takes every feedforward (the box reference,
  the nominal cable pulls, the vehicles' planned accelerations) ``lead_s`` = 2d + T/2 + 1/P ahead. For
  the box this is a prediction of the measured state by the reference's own motion over the lead
  (``box_ahead``: its errors kept), so the box law needs no change.
- **Vehicle gains.** The vehicle position loop (acceleration per metre kp = w^2, kv = 2 w: critically
  damped at w rad/s) must stay slow against the loop's dead time. ``vehicle_loop_omega_radps`` gives
  w = min(6, 0.3 / (2d + T/2 + 1/(6 P))). The rule is fitted to where the full plant (Exp. 3, unknown
  box) loses the circle: at 25 ms each way w = 4.7 is lost at P = 6.5 and 100 Hz, 5.5 at P = 12;
  the rule takes about 80 % of that (3.7 and 4.4 rad/s), and the 6 rad/s of NOTES' retune wherever
  the delay allows it. The attitude lag weighs less than the dead time because the lead already
  carries the feedforward through it.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.core.trajectory import Trajectory
from gcs.core.types import BoxState, Reference

OMEGA_MAX_RADPS = 6.0  # NOTES' retune (kp 36, kv 12): the stiffest the cascade needs
OMEGA_DEAD_TIME_RAD = 0.3  # w times the effective dead time (fitted, about 80 % of the stability limit)


@dataclass(frozen=True)
class LoopTiming:
    """The GCS loop as the vehicles see it."""

    delay_s: float  # transport delay, each way (measurements in, setpoints out)
    period_s: float  # GCS control period (zero-order hold)
    attitude_p_per_s: float  # MC_ROLL_P: the attitude loop's bandwidth, rad/s per rad

    @property
    def dead_time_s(self) -> float:
        """Measurement age at the setpoint's mid-hold: 2 d + T / 2."""
        return 2.0 * self.delay_s + 0.5 * self.period_s

    def lead_s(self) -> float:
        """How far ahead of the measurement the feedforward aims: the dead time plus the attitude lag."""
        return self.dead_time_s + 1.0 / self.attitude_p_per_s

    def vehicle_loop_omega_radps(self) -> float:
        """The vehicle position loop's bandwidth (kp = w^2, kv = 2 w)."""
        effective_s = self.dead_time_s + 1.0 / (6.0 * self.attitude_p_per_s)
        return min(OMEGA_MAX_RADPS, OMEGA_DEAD_TIME_RAD / effective_s)


def box_ahead(box: BoxState, now: Reference, ahead: Reference) -> BoxState:
    """The measured box moved with the reference from ``now`` to ``ahead``: the same errors, stamped
    with ``ahead``'s time. The box law given it and ``ahead`` acts on today's errors with the
    feedforward of the lead's end."""
    (y, z), (vy, vz) = box.p_W_m.tolist(), box.v_W_mps.tolist()
    (ny, nz), (nvy, nvz) = now.p_W_m.tolist(), now.v_W_mps.tolist()
    (ay, az), (avy, avz) = ahead.p_W_m.tolist(), ahead.v_W_mps.tolist()
    return BoxState.from_floats(
        ahead.t_s,
        y + ay - ny,
        z + az - nz,
        box.theta_rad + ahead.theta_rad - now.theta_rad,
        vy + avy - nvy,
        vz + avz - nvz,
        box.omega_radps + ahead.omega_radps - now.omega_radps,
    )


def aimed(trajectory: Trajectory, box: BoxState, now: Reference, lead_s: float) -> tuple[BoxState, Reference]:
    """What the box law is given for the box measured at ``now``'s time (``now``: the reference
    there): the box moved ``lead_s`` ahead with the reference, and the reference there (as they are
    when the lead is 0)."""
    if lead_s <= 0.0:
        return box, now
    ahead = trajectory.at(now.t_s + lead_s)
    return box_ahead(box, now, ahead), ahead
