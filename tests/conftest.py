import math
from pathlib import Path

import numpy as np
import pytest

from gcs import build
from gcs.config import AdaptiveConfig, AllocationConfig, load_config
from gcs.core.control.adaptive import AdaptiveGains, EstimateBounds
from gcs.core.control.allocation import AllocationSettings
from gcs.core.control.geometry import wrench_matrix
from gcs.core.control.wrench import PDGains
from gcs.core.types import Cone

ROOT = Path(__file__).resolve().parent.parent


# The core's tuning objects with gcs.config's defaults (the core holds none), through gcs.build's mapping.
def allocation_settings(**changes) -> AllocationSettings:
    return build.allocation_settings_of(AllocationConfig(**changes))


def adaptive_gains() -> AdaptiveGains:
    return build.adaptive_gains_of(AdaptiveConfig())


def estimate_bounds() -> EstimateBounds:
    return build.estimate_bounds_of(AdaptiveConfig())


def paper_pd_gains() -> PDGains:
    """[pd] has no defaults: the paper's gains, from its Experiment 1."""
    return build.pd_gains_of(load_config(ROOT / "configs/paper_exp1.toml").pd)


@pytest.fixture
def paper_cones():
    d = math.radians
    return Cone(d(115), d(165)), Cone(d(25), d(75))


@pytest.fixture
def paper_D():
    return wrench_matrix(np.array([0.5, 0.9]), np.array([-0.5, 0.9]))
