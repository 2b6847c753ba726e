"""Embedded contacts: the contact model's forces inside the equations of motion, no variables."""

from __future__ import annotations

import numpy as np


class Embedded:
    name = "embedded"

    def variables(self, n_forces: int) -> dict[str, tuple[int, int]]:
        return {}

    def forces(self, modelled, variables):
        return modelled

    def constraints(self, modelled, variables) -> list:
        return []

    def initial_guess(self, modelled: np.ndarray) -> dict[str, np.ndarray]:
        return {}
