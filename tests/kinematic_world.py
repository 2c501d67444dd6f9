"""A free test double for the mission step: four PX4 vehicles and a box without physics.

Commands act at once (OFFBOARD, arm, land; a Land ends landed and disarmed after ``land_s``),
each flying vehicle sits on its reference, and the box follows its reference once the tension is
fully ramped, or stays on the ground (``box_lifts=False``: too heavy, or not held). Fast enough
to fly a whole mission in well under a second at 50 Hz. Out of the plane, each vehicle sits at its
``north_m`` (NED north, m; set it mid-run to displace a vehicle out of the plane) with heading
``yaw_rad``, and the box at ``box_north_m``. ``estimator`` is what each vehicle's estimator reports
of its position (None: nothing).
"""

from __future__ import annotations

import dataclasses
import math

from gcs.core.mission import Phase
from gcs.core.mission_io import CommandKind, CommandOutcome, StepInput, StepOutput, VehicleInput
from gcs.core.mission_step import MissionCore
from gcs.core.types import BoxState, EstimatorPosition, VehicleState


class KinematicWorld:
    def __init__(self, core: MissionCore, *, box_lifts: bool = True, land_s: float = 1.0):
        self.core, self.box_lifts, self.land_s = core, box_lifts, land_s
        self.t_s = 0.0
        self.period_s = core.period_s
        n = len(core.sysids)
        self.modes, self.armed = ["HOLD"] * n, [False] * n
        self.landing_since: list[float | None] = [None] * n
        self.outcomes: list[CommandOutcome] = []
        self.box_age_s = 0.0
        self.aborts = 0
        self.link_age_s = [0.0] * n  # heartbeat and telemetry age per vehicle
        self.nan_vehicle: int | None = None
        self.north_m = [0.3 if j < 2 else -0.3 for j in range(n)]  # out of the plane, positive north
        self.north_mps = [0.0] * n
        self.yaw_rad = [0.0] * n
        self.box_north_m = 0.0
        self.estimator: list[EstimatorPosition | None] = [None] * n  # None: not reported
        self.outputs: list[StepOutput] = []
        y, z, th = core.ground_pose
        self.box = BoxState(0.0, (y, z), th, (0.0, 0.0), 0.0)

    def _reference(self):
        core = self.core
        if core.descent is not None:
            return core.descent.reference
        return core.plan.reference if core.plan is not None else None

    def _box(self, t: float) -> BoxState:
        ref = self._reference()
        carried = (
            self.core.plan is not None and t >= self.core.plan.starts[Phase.LIFT] + self.core.settings.timing.ramp_s
        )
        if ref is None or not self.box_lifts or not carried:
            return dataclasses.replace(self.box, t_s=t)
        r = ref.at(t)
        return BoxState(t, r.p_W_m, r.theta_rad, r.v_W_mps, r.omega_radps)

    def _vehicles(self, t: float, box: BoxState) -> tuple[VehicleInput, ...]:
        ref = self._reference()
        out = []
        for j in range(len(self.modes)):
            if ref is not None and self.armed[j] and self.modes[j] != "LAND":
                refs = self.core.layer.references(ref, t)
                p, v = refs.p_W_m[j], refs.v_W_mps[j]
            else:  # on the ground beside the box
                p, v = (box.p_W_m[0] + (0.4 if j % 2 == 0 else -0.4), 0.1), (0.0, 0.0)
            if j == self.nan_vehicle:
                p = (math.nan, math.nan)
            landed = self.modes[j] == "LAND" and self.landing_since[j] is not None
            out.append(
                VehicleInput(
                    j + 1,
                    VehicleState(t, p, v, 0.0, 0.0),
                    self.link_age_s[j],
                    self.link_age_s[j],
                    self.modes[j],
                    self.armed[j],
                    landed or not self.armed[j],
                    north_m=self.north_m[j],
                    north_mps=self.north_mps[j],
                    yaw_rad=self.yaw_rad[j],
                    estimator=self.estimator[j],
                )
            )
        return tuple(out)

    def step(self) -> StepOutput:
        t = self.t_s
        for j in range(len(self.modes)):
            since = self.landing_since[j]
            if since is not None and t - since >= self.land_s:
                self.armed[j] = False
        box = self._box(t)
        inp = StepInput(
            t,
            box,
            self.box_age_s,
            self._vehicles(t, box),
            t,
            self.aborts,
            tuple(self.outcomes),
            box_north_m=self.box_north_m,
        )
        self.outcomes = []
        out = self.core.step(inp)
        for cmd in out.commands:
            for j in cmd.vehicles:
                if cmd.kind is CommandKind.SET_MODE:
                    self.modes[j] = cmd.mode
                elif cmd.kind is CommandKind.ARM:
                    self.armed[j] = True
                elif cmd.kind is CommandKind.DISARM:
                    self.armed[j] = False
                else:
                    self.modes[j], self.landing_since[j] = "LAND", t
            self.outcomes.append(CommandOutcome(cmd.command_id))
        self.outputs.append(out)
        self.t_s = t + self.period_s
        return out

    def run(self, max_s: float = 120.0, until=None) -> MissionCore:
        """Step until the mission is done, ``until(world)`` holds, or ``max_s`` of mission time."""
        while self.t_s < max_s:
            out = self.step()
            if out.done or (until is not None and until(self)):
                break
        return self.core
