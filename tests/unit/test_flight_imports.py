"""Flying real vehicles loads neither the simulator nor numba (gcs.build maps the config without them)."""

import subprocess
import sys

from tests.conftest import ROOT


def test_launch_imports_no_simulator():
    # A fresh interpreter: in this one, other tests have imported sim_backend already.
    code = (
        "import sys, gcs.flight.launch; "
        "print('numba' in sys.modules, any(m.startswith('sim_backend') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
