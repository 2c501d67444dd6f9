import dataclasses
import functools
import math
from pathlib import Path

import numpy as np
import pytest

from gcs import build
from gcs.config import AdaptiveConfig, AllocationConfig, CircleConfig, ExperimentConfig, MissionConfig, load_config
from gcs.core.control.adaptive import AdaptiveGains, EstimateBounds
from gcs.core.control.allocation import AllocationSettings
from gcs.core.control.geometry import wrench_matrix
from gcs.core.control.wrench import PDGains
from gcs.core.mission import MissionTiming
from gcs.core.trajectory import Circle
from gcs.core.types import Cone

ROOT = Path(__file__).resolve().parent.parent
# The phases of a whole mission flown to its end, after preflight (the order gcs.core.mission_step runs them).
MISSION_PHASES = [
    "stream",
    "offboard",
    "arm",
    "take_up_slack",
    "lift",
    "transfer",
    "track",
    "return",
    "set_down",
    "release",
    "land",
    "done",
]


# The core's tuning objects with gcs.config's defaults (the core holds none), through gcs.build's mapping.
def allocation_settings(**changes) -> AllocationSettings:
    return build.allocation_settings_of(AllocationConfig(**changes))


def adaptive_gains() -> AdaptiveGains:
    return build.adaptive_gains_of(AdaptiveConfig())


def estimate_bounds() -> EstimateBounds:
    return build.estimate_bounds_of(AdaptiveConfig())


@functools.cache
def paper_exp1() -> ExperimentConfig:
    return load_config(ROOT / "configs/paper_exp1.toml")


def paper_pd_gains() -> PDGains:
    """[pd] has no defaults: the paper's gains, from its Experiment 1."""
    return build.pd_gains_of(paper_exp1().pd)


def mission_timing(**changes) -> MissionTiming:
    """[mission]'s defaults with ``changes`` (its keys), through gcs.build.mission_timing_of: track_s is
    then paper_exp1's sim duration (20 s) unless given."""
    return build.mission_timing_of(paper_exp1().model_copy(update={"mission": MissionConfig(**changes)}))


def circle(**changes) -> Circle:
    """[trajectory] kind = "circle" with its defaults (the paper's circle), ``changes`` in Circle's fields."""
    cfg = paper_exp1().model_copy(update={"trajectory": CircleConfig(kind="circle")})
    return dataclasses.replace(build.trajectory_of(cfg), **changes)


@pytest.fixture
def paper_cones():
    d = math.radians
    return Cone(d(115), d(165)), Cone(d(25), d(75))


@pytest.fixture
def paper_D():
    return wrench_matrix(np.array([0.5, 0.9]), np.array([-0.5, 0.9]))
