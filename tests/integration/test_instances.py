"""`--instance N`: two missions from the same config fly side by side, each on its own ports."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow


def test_two_missions_from_one_config_fly_side_by_side(tmp_path):
    # A short tracking phase keeps the test short; generous staleness: two missions share the cores.
    cfg, ports = emulator_config(
        tmp_path, extra="\n[mission]\nstale_s = 2.0\nheartbeat_timeout_s = 5.0\n", duration_s=5.0
    )
    runs = [tmp_path / f"run{n}" for n in (0, 1)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep"]
            + ["--instance", str(n), "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        for n, out in enumerate(runs)
    ]
    try:
        results = [p.communicate(timeout=300) for p in procs]
    finally:
        for p in procs:
            p.kill()
    for p, (stdout, stderr) in zip(procs, results):
        assert p.returncode == 0, stdout[-1500:] + stderr[-1500:]
    summaries = [json.loads((out / "summary.json").read_text()) for out in runs]
    assert all(s["completed"] and s["failsafes"] == [] for s in summaries)
    # Each GCS heard its own emulator only: the instance-1 one published 100 ports up.
    assert f"tcp/127.0.0.1:{int(ports['zenoh'].rsplit(':', 1)[1]) + 100}" in results[1][0]
