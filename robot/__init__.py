"""The planar five-link humanoid and its dynamics in two interchangeable backends.

>>> import robot
>>> cf = robot.humanoid("closed_form")
>>> pn = robot.humanoid("pinocchio")
>>> M = cf.mass_matrix([1.5, 6.0, 0.2, 3.0, 6.0])
"""

from __future__ import annotations

from functools import lru_cache

from robot.model import Model
from robot.params import HumanoidParams
from robot.urdf import EXAMPLES, HUMANOID_URDF

BACKENDS = ("closed_form", "pinocchio", "lagrange")
#: The backend every entry point uses unless told otherwise (ocp.Problem, ocp.solve, sweeps, the
#: CLI): Pinocchio's, the fastest to evaluate and the one every benchmark measures.
DEFAULT_BACKEND = "pinocchio"


def humanoid(backend: str = DEFAULT_BACKEND, params: HumanoidParams | None = None) -> Model:
    """The thesis's humanoid as a :class:`Model` (built once per backend and parameters).

    Parameters
    ----------
    backend
        ``"closed_form"`` (the thesis's hand-derived formulas), ``"pinocchio"`` (Pinocchio's
        algorithms on the URDF, evaluated on casadi.SX; ``DEFAULT_BACKEND``) or ``"lagrange"`` (energies
        differentiated symbolically, as a computer-algebra derivation would).
    params
        Parameters; the thesis's (Table 3.1) by default.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if params is not None and not isinstance(params, HumanoidParams):
        raise ValueError(f"params must be a HumanoidParams, got {type(params).__name__}")
    return _humanoid(backend, params or HumanoidParams())


@lru_cache(maxsize=None)
def _humanoid(backend: str, params: HumanoidParams) -> Model:
    # Models are immutable; sharing one lets the NLP cache recognise it (and saves the build).
    if backend == "closed_form":
        from robot import closed_form

        return closed_form.build(params)
    if backend == "pinocchio":
        from robot import pinocchio_backend

        return pinocchio_backend.humanoid(params)
    if backend == "lagrange":
        from robot import lagrange

        return lagrange.build(params)


def load_urdf(path, points=None, gravity=None, name=None) -> Model:
    """Any planar serial-chain URDF (revolute, continuous and prismatic joints, in any plane)
    through the Pinocchio backend: see :func:`robot.pinocchio_backend.load_urdf`."""
    from robot import pinocchio_backend

    return pinocchio_backend.load_urdf(path, points=points, gravity=gravity, name=name)


__all__ = ["BACKENDS", "DEFAULT_BACKEND", "EXAMPLES", "HUMANOID_URDF", "HumanoidParams", "Model", "humanoid", "load_urdf"]
