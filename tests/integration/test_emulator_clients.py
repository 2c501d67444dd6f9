"""Real clients against `catenary emulate`: MAVSDK 4.x and MAVProxy, each in its own process."""

import json
import subprocess
import sys
import time

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import MavClient, emulator_config, running_emulator

pytestmark = pytest.mark.slow
POSCTL = 3 << 16  # PX4's offboard-loss failover by default (COM_OBL_RC_ACT 0: Position)


def test_mavsdk_discovers_arms_flies_offboard_and_sees_the_failsafe(tmp_path):
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg):
        observer = MavClient(ports["api_send"], ports["api_bind"])  # vehicle 1's API link
        try:
            proc = subprocess.run(
                [sys.executable, str(ROOT / "tests/integration/mavsdk_client.py"), str(ports["gcs_send"])],
                capture_output=True,
                text=True,
                timeout=60,
                cwd=ROOT,
            )
            assert proc.returncode == 0, proc.stderr[-2000:]
            seen = json.loads(proc.stdout.strip().splitlines()[-1])
            assert seen["system_ids"] == [1, 2, 3, 4]
            assert seen["attitude_w"] == pytest.approx(1.0, abs=0.05)
            assert seen["flight_mode_offboard"] == "OFFBOARD" and seen["armed"]
            assert seen["relative_altitude_m_after"] > seen["relative_altitude_m_before"] + 0.3
            observer.drain()
            hold = observer.wait("HEARTBEAT", 5, lambda m: m.custom_mode == POSCTL)
            assert hold is not None
            # Heartbeats come at 1 Hz, so the mode is seen up to 1 s after it changed.
            assert time.time() - seen["stopped_streaming_at"] < 1.5 + 1.0
        finally:
            observer.close()
