"""`catenary simulate --plant full` figures from the command line: the path and snapshots are always
written, the GIFs report their progress (one line per quarter off a terminal) and `--no-gif` skips
them. Exp. 2 shortened to 3 s keeps each run to seconds."""

import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_exp2(tmp_path_factory):
    text = (ROOT / "configs/full_exp2.toml").read_text()
    assert "duration_s = 20.0\n" in text and "metrics_window_s = [10.0, 20.0]\n" in text
    text = text.replace("duration_s = 20.0\n", "duration_s = 3.0\n", 1)
    text = text.replace("metrics_window_s = [10.0, 20.0]\n", "metrics_window_s = [1.0, 3.0]\n", 1)
    path = tmp_path_factory.mktemp("cfg") / "short_exp2.toml"
    path.write_text(text)
    return path


def simulate(config, out, *extra):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs.cli",
            "simulate",
            "--plant",
            "full",
            "--config",
            str(config),
            "--out",
            str(out),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def test_gifs_report_progress_and_the_path_and_snapshots_are_written(short_exp2, tmp_path):
    proc = simulate(short_exp2, tmp_path)
    assert (tmp_path / "qp.gif").read_bytes()[:6] == b"GIF89a"
    lines = [line for line in proc.stderr.splitlines() if line.startswith("gif qp.gif: ")]
    assert lines[-1] == "gif qp.gif: 100%", proc.stderr[-2000:]
    assert 2 <= len(lines) <= 5  # a line per quarter, not one per frame
    for name in ("path_qp.png", "snapshots_qp.png", "tracking.png", "tensions_qp.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == PNG and len(data) > 10_000, name


def test_no_gif_writes_no_gif_and_says_nothing_about_one(short_exp2, tmp_path):
    proc = simulate(short_exp2, tmp_path, "--no-gif")
    assert list(tmp_path.glob("*.gif")) == []
    assert "gif" not in proc.stderr
    for name in ("path_qp.png", "snapshots_qp.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG, name
