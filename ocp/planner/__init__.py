"""The thesis's hybrid planner (Section 1.1.2, Chapter 6): a roadmap of postures that can be held
still, joined by short optimal motions, whose cheapest routes start the whole task's solve.

- :mod:`ocp.planner.statics`: static feasibility and the projection of samples onto it;
- :mod:`ocp.planner.roadmap`: the roadmap (PRM*), its edges solved on Dask, its folder;
- :mod:`ocp.planner.search`: ``plan(task, start, goal, budget=...)``, the any-time search.
"""

from ocp.planner.search import plan
from ocp.planner.roadmap import Roadmap
from ocp.planner.statics import Statics

__all__ = ["Roadmap", "Statics", "plan"]
