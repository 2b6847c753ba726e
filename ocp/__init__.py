"""Direct transcription of contact-rich tasks into parametric NLPs, solved with Ipopt (or FATROP).

>>> import ocp, robot
>>> task = ocp.humanoid_task("supine_to_standing")                     # doctest: +SKIP
>>> problem = ocp.Problem(task, robot.humanoid())                      # doctest: +SKIP
>>> result = problem.solve(ocp.Values(weights={"L_yH": 500.0}))        # doctest: +SKIP

The core, which imports no application: ``ocp.tasks`` and ``ocp.terms`` (tasks as data made of
named terms), ``ocp.transcriptions`` (the schemes), ``ocp.contacts`` (the contact formulations),
``ocp.formulation`` (what they share), ``ocp.assembly`` (the block-structured NLP),
``ocp.fatrop`` (its stage-wise form, for FATROP), ``ocp.codegen``, ``ocp.budget``, ``ocp.inputs``
(what a solve takes), ``ocp.problem`` (the parametric :class:`Problem`) and ``ocp.result`` (the
:class:`Result`).

The applications, each a subpackage built on the core: ``ocp.strategies`` (solving several
times: coarse start, mesh refinement, the one-call ``solve``), ``ocp.fidelity`` (the fidelity
check and the simulator), ``ocp.mpc`` (the closed loop), ``ocp.explore`` (sweeps, Pareto fronts,
multistart), ``ocp.planner`` (the roadmap planner between two postures), ``ocp.humanoid`` (the
thesis's robot and studies) and ``ocp.cli``. They load when first used: ``import ocp`` loads the
core only.
"""

import importlib

from ocp.inputs import Boundary, Guess, Values
from ocp.problem import Problem
from ocp.result import Result
from ocp.tasks import Task
from ocp.terms import Acceleration, PointHeight, Torque, Velocity

#: Names of the applications offered here, loaded on first use (PEP 562).
_APPLICATIONS = {"solve": "ocp.strategies", "sweep": "ocp.explore", "plan": "ocp.planner",
                 "TASK_NAMES": "ocp.humanoid", "FootConstraint": "ocp.humanoid", "Weights": "ocp.humanoid",
                 "humanoid_task": "ocp.humanoid"}


def __getattr__(name: str):
    if name in _APPLICATIONS:
        return getattr(importlib.import_module(_APPLICATIONS[name]), name)
    raise AttributeError(f"module 'ocp' has no attribute {name!r}")


__all__ = ["TASK_NAMES", "Acceleration", "Boundary", "FootConstraint", "Guess", "PointHeight", "Problem", "Result",
           "Task", "Torque", "Values", "Velocity", "Weights", "humanoid_task", "plan", "solve", "sweep"]
