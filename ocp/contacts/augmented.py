"""Augmented contacts: the forces are NLP variables tied to the contact model by equalities.

The thesis found this formulation converges in fewer iterations (Section 5.2.2): the forces
become independent directions for Ipopt, and the stiff contact law is one equality per force.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class Augmented:
    name = "augmented"

    def variables(self, n_forces: int) -> dict[str, tuple[int, int]]:
        return {"f": (2, n_forces)}

    def forces(self, modelled, variables):
        return variables["f"]

    def constraints(self, modelled, variables) -> list:
        residual = ca.vec(variables["f"] - modelled)
        n = residual.numel()
        return [("force_model", residual, np.zeros(n), np.zeros(n))]

    def initial_guess(self, modelled: np.ndarray) -> dict[str, np.ndarray]:
        return {"f": np.array(modelled, dtype=float)}
