"""Many solves of one task: sweeps over a grid of settings (on Dask), Pareto fronts of cost
terms and multistart from perturbed guesses, each into a folder of runs that can be resumed."""

from ocp.explore.multistart import multistart
from ocp.explore.pareto import pareto
from ocp.explore.sweeps import sweep

__all__ = ["multistart", "pareto", "sweep"]
