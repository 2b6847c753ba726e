"""Contact formulations: how the contact model's forces enter the NLP (Section 5.2.2).

Every formulation answers the same three questions on one interval, whatever the scheme:

- ``variables(n_forces)``: the NLP variables it adds, {name: (rows, columns)} of the symbol on
  one interval (the Result's block of each is time-major, the transpose per interval);
- ``forces(modelled, variables)``: the forces (2 x n_forces, [F_t; F_n] per column) that act in
  the equations of motion, given the contact model's forces at the state;
- ``constraints(modelled, variables)``: the constraints it adds, as [(name, expression, lower,
  upper)];

and ``initial_guess(modelled)``: values of its variables from the modelled forces
(N, n_forces, 2) of the initial guess. A new formulation (complementarity, say) is one new file
here and one line in :data:`FORMULATIONS`.
"""

from __future__ import annotations

from ocp.contacts.augmented import Augmented
from ocp.contacts.embedded import Embedded

FORMULATIONS = {"embedded": Embedded, "augmented": Augmented}


def formulation(name: str):
    if name not in FORMULATIONS:
        raise ValueError(f"unknown contact mode {name!r}; choose one of {', '.join(FORMULATIONS)}")
    return FORMULATIONS[name]()


__all__ = ["FORMULATIONS", "Augmented", "Embedded", "formulation"]
