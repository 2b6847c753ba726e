"""The thesis's hybrid planner (Section 1.1.2, Chapter 6): a roadmap of postures that can be held
still, joined by short optimal motions, whose cheapest routes start the whole task's solve.

- :mod:`ocp.planner.statics`: static feasibility and the projection of samples onto it;
- :mod:`ocp.planner.roadmap`: the roadmap (PRM*), its edges solved on Dask, its folder;
- :mod:`ocp.planner.search`: ``plan(task, start, goal, budget=...)``, the any-time search.
"""

import importlib

# Loaded on first use (PEP 562): the CLI reads a default from one module without the others.
_NAMES = {"plan": "ocp.planner.search", "Roadmap": "ocp.planner.roadmap", "Statics": "ocp.planner.statics"}


def __getattr__(name: str):
    if name in _NAMES:
        return getattr(importlib.import_module(_NAMES[name]), name)
    raise AttributeError(f"module 'ocp.planner' has no attribute {name!r}")


__all__ = ["Roadmap", "Statics", "plan"]
