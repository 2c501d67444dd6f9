"""`catenary emulate --lockstep`: the plant waits for every flying vehicle's setpoint each period."""

import pytest

from bench.lockstep_client import LockstepTeam
from tests.integration.emulator_fixtures import emulator_config, running_emulator

pytestmark = pytest.mark.slow


def test_lockstep_runs_faster_than_real_time_and_flies_all_four(tmp_path):
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg, "--lockstep"):
        team = LockstepTeam(ports)
        try:
            # Before anyone streams the emulator keeps real-time pace; once the stream is fresh it
            # advances one 10 ms period per round of four setpoints.
            sim_s, wall_s, armed_s = team.fly(periods=500, thrust=0.6, arm_after=150)
            assert armed_s == pytest.approx(349 * 0.01, abs=1e-5)  # exactly one period per round (us stamps)
            assert sim_s / wall_s > 1.0
            assert all(z < -0.3 for z in team.last_z_ned), team.last_z_ned  # all four climbed
            assert team.telemetry.get("HEARTBEAT", 0) >= 4
        finally:
            team.close()
