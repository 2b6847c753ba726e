"""Progress of long Ipopt phases, shown without ``verbose``.

A phase with more than :data:`VARIABLES` variables (N of about 650 and more on the humanoid)
runs for minutes: from N = 2000 an iteration takes about a second. Its solver gets a
:class:`Progress` as Ipopt's iteration callback, which prints one line on stderr every
:data:`EVERY` seconds once the phase has run that long (iteration, objective, largest constraint
violation, elapsed time) and one when the phase ends. A phase shorter than that prints nothing,
and smaller NLPs get no callback at all (it would cost each iteration a Python call).
"""

from __future__ import annotations

import sys
import time

import casadi as ca
import numpy as np

VARIABLES = 20_000
EVERY = 10.0  # s between lines


class Progress(ca.Callback):
    """Ipopt's iteration callback for one NLP (``nx`` variables, ``ng`` rows); see the module.

    :meth:`start` names the phase and gives its bounds before each solve, :meth:`finish` ends it.
    ``write`` takes each line (default: stderr).
    """

    def __init__(self, name: str, nx: int, ng: int, write=None):
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.write = write or (lambda line: print(line, file=sys.stderr, flush=True))
        self.label, self.bounds, self.t0, self.last, self.iteration, self.shown = "", None, 0.0, 0.0, 0, False
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        size = {"x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng, "f": 1}.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(size, 1) if size else ca.Sparsity(0, 0)

    def start(self, label: str, lbx, ubx, lbg, ubg) -> None:
        self.label, self.bounds = label, tuple(np.asarray(b, dtype=float) for b in (lbx, ubx, lbg, ubg))
        self.t0 = self.last = time.perf_counter()
        self.iteration, self.shown = 0, False

    def eval(self, arg):
        self.iteration += 1
        now = time.perf_counter()
        if now - self.last >= EVERY:
            self.last, self.shown = now, True
            x, g = np.array(arg[0]).ravel(), np.array(arg[2]).ravel()
            lbx, ubx, lbg, ubg = self.bounds
            violation = max(np.max(np.maximum(lbg - g, g - ubg), initial=0.0),
                            np.max(np.maximum(lbx - x, x - ubx), initial=0.0))
            self.write(f"{self.label}: iteration {self.iteration}, {now - self.t0:.0f} s, objective "
                       f"{float(arg[1]):.6g}, largest constraint violation {violation:.1e}")
        return [0]

    def finish(self, status: str, iterations: int) -> None:
        if self.shown:  # a phase that showed its progress says how it ended
            self.write(f"{self.label}: {status} after {iterations} iterations, {time.perf_counter() - self.t0:.0f} s")


__all__ = ["EVERY", "VARIABLES", "Progress"]
