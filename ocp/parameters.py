"""Named NLP parameters: declared once, packed into nlpsol's ``p`` by name, never by offset.

In the spirit of acados' parameter manager and ``casadi.tools`` structs: every piece of a
problem (the transcription's time step, each cost term's weight, the contact model, the foot)
declares the parameters it reads; the spec hands back their symbols by name when the NLP is
built, and packs values by name when it is solved.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class ParameterSpec:
    """An ordered set of named parameter vectors."""

    def __init__(self) -> None:
        self._sizes: dict[str, int] = {}

    def add(self, name: str, size: int = 1) -> None:
        if name in self._sizes:
            raise ValueError(f"parameter {name!r} is declared twice (two terms with one name?)")
        self._sizes[name] = int(size)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._sizes)

    @property
    def size(self) -> int:
        return sum(self._sizes.values())

    def _slices(self):
        start = 0
        for name, size in self._sizes.items():
            yield name, slice(start, start + size)
            start += size

    def symbols(self, p: ca.SX) -> dict[str, ca.SX]:
        """Each parameter's part of the symbolic vector ``p`` (of length :attr:`size`)."""
        if p.numel() != self.size:
            raise ValueError(f"parameter vector has {p.numel()} entries, the spec {self.size}")
        return {name: p[s] for name, s in self._slices()}

    def pack(self, values: dict) -> np.ndarray:
        """The flat vector for nlpsol's ``p``; every declared name must be given, finite."""
        missing = [name for name in self._sizes if name not in values]
        extra = [name for name in values if name not in self._sizes]
        if missing or extra:
            raise ValueError(f"parameter values: missing {missing}, unknown {extra}")
        out = np.empty(self.size)
        for name, s in self._slices():
            value = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if value.size != s.stop - s.start:
                raise ValueError(f"parameter {name!r} needs {s.stop - s.start} values, got {value.size}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"parameter {name!r} must be finite, got {value}")
            out[s] = value
        return out

    def unpack(self, vector) -> dict[str, np.ndarray]:
        vector = np.asarray(vector, dtype=float).ravel()
        return {name: vector[s] for name, s in self._slices()}
