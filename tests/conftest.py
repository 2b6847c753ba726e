"""Shared test setup: a seeded generator, both backends of the humanoid, and reference URDFs."""

from __future__ import annotations

import numpy as np
import pytest

import robot
from robot.urdf import example_robot_urdf

SEED = 20261214


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


@pytest.fixture(scope="session")
def models() -> dict[str, robot.Model]:
    return {backend: robot.humanoid(backend) for backend in robot.BACKENDS}


@pytest.fixture(scope="session", params=robot.BACKENDS)
def model(request, models) -> robot.Model:
    return models[request.param]


@pytest.fixture(scope="session")
def double_pendulum_urdf():
    return example_robot_urdf("double_pendulum_description", "double_pendulum_simple.urdf")
