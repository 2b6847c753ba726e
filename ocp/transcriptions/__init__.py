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
- ``initial_guess(layout, start, goal, T)``: state and input guesses (contact variables come
  from the contact formulation);
- ``sample(values, grids, t_nodes, t)``: the solution at any times by the scheme's own
  interpolation.

A new scheme is one new file here and one line in :data:`TRANSCRIPTIONS`.
"""

from __future__ import annotations

from ocp.transcriptions.midpoint import Midpoint

TRANSCRIPTIONS = {"midpoint": Midpoint}


def transcription(name: str):
    if name not in TRANSCRIPTIONS:
        raise ValueError(f"unknown transcription {name!r}; choose one of {', '.join(TRANSCRIPTIONS)}")
    return TRANSCRIPTIONS[name]()


__all__ = ["TRANSCRIPTIONS", "Midpoint", "transcription"]
