"""MAVProxy (driven through its stdin) sees an emulated vehicle, its mode and its arming."""

import shutil
import subprocess
import time

import pytest

from tests.integration.emulator_fixtures import emulator_config, running_emulator

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("mavproxy.py") is None, reason="MAVProxy not installed"),
]


def test_mavproxy_sees_vehicle_mode_and_arming(tmp_path):
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg):
        proc = subprocess.Popen(
            [
                "mavproxy.py",
                f"--master=udpin:127.0.0.1:{ports['gcs_send']}",
                "--target-system=1",
                "--nowait",
                "--default-modules=link,arm,mode,param",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
        )
        try:
            time.sleep(4)
            proc.stdin.write("arm throttle\n")
            proc.stdin.flush()
            time.sleep(3)
            proc.stdin.write("exit\n")
            proc.stdin.flush()
            out, _ = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert "Detected vehicle 1:1" in out, out[-2000:]
        assert "Mode LOITER" in out  # PX4's AUTO.LOITER (Hold), decoded from custom_mode by MAVProxy
        assert "ARMED" in out and "Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED" in out, out[-2000:]
        assert "fence breach" not in out.lower()
