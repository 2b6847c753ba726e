"""Transcriptions: how a continuous task becomes a finite NLP. One file per scheme.

A transcription (rockit's ``method``, bioptim's ``ode_solver``) provides

- ``parameters``: the scheme's own NLP parameters {name: size} (the time step, say) and
  ``parameter_values(task)`` their values;
- ``layout(nq, N, variables)``: the NLP's named variable blocks (:class:`ocp.assembly.Layout`),
  each on a named time grid, with the contact formulation's per-interval ``variables``;
- ``times(grid, t_nodes)``: the times of each grid;
- ``stages(formulation, layout)``: the :class:`ocp.assembly.Stage` pieces, with their
  constraints, their bounds and their named outputs (``cost:<term>``, ``forces``,
  ``base_reaction``, each constraint by name), each stage labelled with the grid it lives on;
- ``bounds(layout, lower, upper, start, goal)``: variable bounds;
- ``initial_guess(layout, start, goal, T, nodes=None)``: state and input guesses (contact
  variables come from the contact formulation); ``nodes`` the task's non-uniform grid;
- ``sample(values, grids, t_nodes, t)``: the solution at any times by the scheme's own
  interpolation;

and, optionally, ``pseudo_static_scheme`` (the name of the scheme that solves the pseudo-static
phase of PS+D for one that has no such form) and ``complete_guess(layout, guess, known, p,
t_nodes)`` (the blocks the scheme derives from q, v and u), ``key`` (its name and structural
options, when it has options) with ``options`` (the keyword arguments that rebuild it) and
``check(task)`` (refuses a task its structure cannot solve faithfully).

A new scheme is one new file here and one line in :data:`TRANSCRIPTIONS`.
"""

from __future__ import annotations

from ocp.transcriptions.hermite_simpson import HermiteSimpson
from ocp.transcriptions.midpoint import Midpoint
from ocp.transcriptions.multibody import Multibody
from ocp.transcriptions.multiple_shooting import MultipleShooting

TRANSCRIPTIONS = {"midpoint": Midpoint, "hermite_simpson": HermiteSimpson, "multibody": Multibody,
                  "multiple_shooting": MultipleShooting}


def transcription(name, **options):
    """The scheme called ``name`` built with ``options`` (e.g. ``substeps=64``), or ``name``
    itself when it is already a scheme."""
    if not isinstance(name, str):
        if type(name) not in TRANSCRIPTIONS.values():
            raise ValueError(f"transcription must be a name ({', '.join(TRANSCRIPTIONS)}) or one of their "
                             f"schemes, got {name!r}")
        return name
    if name not in TRANSCRIPTIONS:
        raise ValueError(f"unknown transcription {name!r}; choose one of {', '.join(TRANSCRIPTIONS)}")
    try:
        return TRANSCRIPTIONS[name](**options)
    except TypeError as err:  # an option the scheme does not have
        raise ValueError(f"transcription {name!r}: {err}") from None


def scheme_key(scheme) -> tuple:
    """What distinguishes the NLPs of a scheme: its name and any structural option."""
    return getattr(scheme, "key", (scheme.name,))


def scheme_options(scheme) -> dict:
    """The options a scheme was built with (saved in a Result to rebuild it)."""
    return dict(getattr(scheme, "options", {}))


__all__ = ["TRANSCRIPTIONS", "HermiteSimpson", "Midpoint", "Multibody", "MultipleShooting", "scheme_key",
           "scheme_options", "transcription"]
