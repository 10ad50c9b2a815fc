import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from cobot3d import Robot

# Seeded, reproducible property tests (STYLE.md rule 8).
settings.register_profile(
    "default",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
settings.load_profile("default")

REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "reference-vectors.json"


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.prototype()


@pytest.fixture(scope="session")
def reference() -> dict:
    return json.loads(REFERENCE.read_text())


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
