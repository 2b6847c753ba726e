"""Transcriptions: how a continuous task becomes a finite NLP. One file per scheme.

A transcription (rockit's ``method``, bioptim's ``ode_solver``) provides

- ``parameters``: the scheme's own NLP parameters {name: size} (the time step, say) and
  ``parameter_values(task)`` their values;
- ``layout(nq, N, variables)``: the NLP's named variable blocks (:class:`ocp.assembly.Layout`),
  each on a named time grid, with the contact formulation's per-interval ``variables``;
- ``times(grid, t_nodes)``: the times of each grid;
- ``stages(formulation, layout)``: the :class:`ocp.assembly.Stage` pieces, with their
  constraints, their bounds and their named outputs (``cost:<term>``, ``forces``,
  ``reaction``, each constraint by name), each stage labelled with the grid it lives on;
- ``bounds(layout, lower, upper, start, goal)``: variable bounds;
- ``initial_guess(layout, start, goal, T, nodes=None)``: state and input guesses (contact
  variables come from the contact formulation); ``nodes`` the task's non-uniform grid;
- ``sample(values, grids, t_nodes, t)``: the solution at any times by the scheme's own
  interpolation;

and, optionally, ``pseudo_static_scheme`` (the name of the scheme that solves the pseudo-static
phase of PS+D for one that has no such form) and ``complete_guess(layout, guess, known, p,
t_nodes)`` (the blocks the scheme derives from q, v and u).

A new scheme is one new file here and one line in :data:`TRANSCRIPTIONS`.
"""

from __future__ import annotations

from ocp.transcriptions.hermite_simpson import HermiteSimpson
from ocp.transcriptions.midpoint import Midpoint
from ocp.transcriptions.multibody import Multibody

TRANSCRIPTIONS = {"midpoint": Midpoint, "hermite_simpson": HermiteSimpson, "multibody": Multibody}


def transcription(name: str):
    if name not in TRANSCRIPTIONS:
        raise ValueError(f"unknown transcription {name!r}; choose one of {', '.join(TRANSCRIPTIONS)}")
    return TRANSCRIPTIONS[name]()


__all__ = ["TRANSCRIPTIONS", "HermiteSimpson", "Midpoint", "Multibody", "transcription"]
