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


@pytest.fixture(scope="session")
def pendulum(double_pendulum_urdf):
    """example-robot-data's double pendulum and its swing-up from hanging to upright (2 s)."""
    from ocp.humanoid import Weights
    from ocp.tasks import Task

    model = robot.load_urdf(double_pendulum_urdf, points=["joint1", "link3"])
    task = Task(name="swing_up", start=(np.pi, 0.0), goal=(0.0, 0.0), contacts=(),
                costs=Weights(u=(1.0, 1.0), qd=0.01, qdd=0.01).terms(), N=30, T=2.0, ground=False,
                q_lower=(-2 * np.pi, -2 * np.pi), q_upper=(2 * np.pi, 2 * np.pi))
    return model, task
