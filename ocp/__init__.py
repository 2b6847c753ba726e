"""Midpoint-rule collocation of getting-up tasks into NLPs, solved with Ipopt.

>>> import ocp
>>> result = ocp.solve("supine_to_standing", backend="pinocchio")  # doctest: +SKIP

``ocp.tasks`` holds tasks as plain data, ``ocp.transcription`` builds the NLP from any
:class:`robot.Model`, ``ocp.assembly`` gathers its derivatives, ``ocp.solver`` runs Ipopt and
``ocp.result`` holds the :class:`Result`.
"""

from ocp.result import Result
from ocp.solver import solve
from ocp.tasks import TASK_NAMES, Task, Weights, humanoid_task

__all__ = ["TASK_NAMES", "Result", "Task", "Weights", "humanoid_task", "solve"]
