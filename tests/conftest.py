"""Shared test setup: a seeded generator, both backends of the humanoid, a short task to follow,
reference URDFs, and a disk to fill."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess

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
def raise_arms():
    """Makes the task of a short plan to follow: standing, raising the arms by 40 degrees in 1 s,
    N = 20; ``margin`` (m) keeps the feet's centre of pressure inside the sole (for MuJoCo)."""
    from ocp.humanoid import foot_of, humanoid_task, with_foot_margin
    from robot import postures

    base = humanoid_task("supine_to_standing")
    raised = np.array(base.goal)
    raised[3] += np.radians(40)
    goal, _ = postures.nearest_feasible(robot.humanoid("closed_form"), raised, base.contacts, base.contact,
                                        foot_of(base))
    task = base.with_options(name="raise_arms", start=base.goal, goal=tuple(goal), N=20, T=1.0)
    return lambda margin=0.0: with_foot_margin(task, margin)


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


class SmallDisk:
    """A tmpfs of its own at ``path``, to fill up."""

    def __init__(self, path):
        self.path = path

    def fill(self, pages_left: int = 0) -> None:
        """(Re)write ``path / "filler"`` until the disk is full, then free exactly ``pages_left`` pages."""
        (self.path / "filler").unlink(missing_ok=True)
        block = os.statvfs(self.path).f_bsize
        spare = self.path / "spare"
        spare.write_bytes(b"\0" * block * pages_left)
        with open(self.path / "filler", "wb", buffering=0) as filler:
            with pytest.raises(OSError) as full:
                while True:
                    filler.write(b"\0" * block)
        assert full.value.errno == errno.ENOSPC
        spare.unlink()
        assert os.statvfs(self.path).f_bavail == pages_left


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs mounted for the test (root only), unmounted afterwards."""
    if shutil.which("mount") is None:
        pytest.skip("a full disk is a tmpfs of its own, and there is no mount command to mount one")
    path = tmp_path / "disk"
    path.mkdir()
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "getup-test", str(path)],
                           capture_output=True, text=True)
    if mount.returncode != 0:
        pytest.skip("a full disk is a tmpfs of its own, and mounting one needs root (CAP_SYS_ADMIN): "
                    f"{(mount.stderr or mount.stdout).strip()}")
    try:
        yield SmallDisk(path)
    finally:
        subprocess.run(["umount", "--lazy", str(path)], check=True)  # even if a failed test left a file open


@pytest.fixture
def overrides_modes(tmp_path_factory) -> None:
    """Skips unless this process writes into a read-only folder (root, with CAP_DAC_OVERRIDE)."""
    probe = tmp_path_factory.mktemp("probe") / "read-only"
    probe.mkdir(0o555)
    try:
        (probe / "x").touch()
    except PermissionError:
        pytest.skip("only a process with CAP_DAC_OVERRIDE (root) writes into a read-only folder")
    finally:
        probe.chmod(0o755)


@pytest.fixture
def unprivileged() -> list[str]:
    """A command prefix that runs a child without the power to write what its mode forbids: as
    root, setpriv drops CAP_DAC_OVERRIDE (and CAP_DAC_READ_SEARCH); as anyone else, nothing."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("as root, running a child without CAP_DAC_OVERRIDE needs setpriv (util-linux)")
    caps = "-dac_override,-dac_read_search"
    return [setpriv, f"--bounding-set={caps}", f"--inh-caps={caps}", "--"]
