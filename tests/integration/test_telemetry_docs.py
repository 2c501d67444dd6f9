"""The ten-line subscriber that opens docs/telemetry.md works as printed against a running mission.

The snippet is taken from the page itself; only the GCS's endpoint is moved from the default 7447 to
the free port this test's mission listens on.
"""

import re
import subprocess
import sys
import time

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow


def docs_subscriber() -> str:
    page = (ROOT / "docs/telemetry.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.S)
    assert blocks, "docs/telemetry.md has no python example"
    snippet = blocks[0]
    code_lines = [line for line in snippet.splitlines() if line.strip()]
    assert len(code_lines) <= 10, f"the example has {len(code_lines)} lines of code"
    assert "tcp/127.0.0.1:7447" in snippet  # the GCS's default endpoint, as the page says
    return snippet


def test_the_documented_subscriber_prints_the_box_state(tmp_path):
    cfg, ports = emulator_config(tmp_path, duration_s=10.0)
    snippet = docs_subscriber().replace("tcp/127.0.0.1:7447", ports["zenoh"])
    mission = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(tmp_path / "run")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=ROOT,
    )
    try:
        time.sleep(2.0)  # the GCS's Zenoh session opens before the flight starts
        reader = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, timeout=60)
    finally:
        mission.terminate()
        mission.wait(timeout=60)
    lines = reader.stdout.splitlines()
    assert reader.returncode == 0 and len(lines) == 10, reader.stdout + reader.stderr
    assert all(re.fullmatch(r"\s*[\d.]+ s  \w+\s+y, z = \[.+\] m", line) for line in lines), lines
