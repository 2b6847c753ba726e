"""Direct collocation of contact-rich tasks into parametric NLPs, solved with Ipopt.

>>> import ocp
>>> problem = ocp.Problem("supine_to_standing", backend="pinocchio")  # doctest: +SKIP
>>> result = problem.solve(weights={"L_yH": 500.0})                   # doctest: +SKIP

``ocp.tasks`` and ``ocp.terms`` hold tasks as data made of named terms, ``ocp.humanoid`` the
humanoid's tasks, ``ocp.transcriptions`` the schemes and ``ocp.contacts`` the contact
formulations, ``ocp.formulation`` what they share, ``ocp.assembly`` the block-structured NLP,
``ocp.problem`` the parametric :class:`Problem` and ``ocp.result`` the :class:`Result`.
"""

from ocp.humanoid import TASK_NAMES, FootConstraint, Weights, humanoid_task
from ocp.problem import Problem
from ocp.result import Result
from ocp.solver import solve
from ocp.sweeps import sweep
from ocp.tasks import Task
from ocp.terms import Acceleration, PointHeight, Torque, Velocity

__all__ = ["TASK_NAMES", "Acceleration", "FootConstraint", "PointHeight", "Problem", "Result", "Task", "Torque",
           "Velocity", "Weights", "humanoid_task", "solve", "sweep"]
