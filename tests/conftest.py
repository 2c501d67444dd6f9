import math
from pathlib import Path

import numpy as np
import pytest

from gcs.core.control.geometry import wrench_matrix
from gcs.core.types import Cone

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def paper_cones():
    d = math.radians
    return Cone(d(115), d(165)), Cone(d(25), d(75))


@pytest.fixture
def paper_D():
    return wrench_matrix(np.array([0.5, 0.9]), np.array([-0.5, 0.9]))
