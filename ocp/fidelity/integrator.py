"""The robot's ODE under the contact law, integrated by CVODES: what the fidelity check re-runs
plans with and the simulator steps through.

The state is x = (q, v); the control is affine in time over each unit interval, the contact
forces are the task's smooth law on its contact points, and an optional force acts on one
link's centre of mass (a push).
"""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
from cachetools import LRUCache

from ocp.assembly import Functions
from ocp.codegen import compile_functions
from robot.contact import ContactModel

MAX_NUM_STEPS = 200_000  # CVODES steps per interval before it gives up

# The most recent integrators, keyed by id(model): each holds its model, so no id is reused while cached.
_INTEGRATORS: LRUCache = LRUCache(maxsize=32)


class Integrator:
    """The unit-interval integrator of one model and force-point set, and its maps by N."""

    def __init__(self, model, force_points: tuple[int, ...], rtol: float, atol: float, max_num_steps: int,
                 push_link: int | None = None, compiled: bool = True):
        nq, nc = model.nq, len(ContactModel.names())
        self.model, self.force_points, self.nq = model, force_points, nq  # keeps the model (and its id) alive
        self.push_link = push_link
        x, s = ca.SX.sym("x", 2 * nq), ca.SX.sym("s")
        # [u(0); u(1); contact parameters; dt], then [F_x; F_y] on link push_link's CoM when it has one
        p = ca.SX.sym("p", 2 * nq + nc + 1 + (0 if push_link is None else 2))
        q, v = x[:nq], x[nq:]
        u0, u1, dt = p[:nq], p[nq:2 * nq], p[2 * nq + nc]
        contact = ContactModel.symbolic(dict(zip(ContactModel.names(), ca.vertsplit(p[2 * nq:2 * nq + nc]))))
        positions, velocities = model.points(q), model.point_velocities(q, v)
        forces = ca.SX.zeros(2, model.n_points)
        for k in force_points:
            forces[:, k] = contact.forces(positions[1, k], velocities[0, k])
        tau = u0 + s * (u1 - u0) + model.contact_torques(q, forces)
        if push_link is not None:  # an external force at a link's centre of mass (ocp.fidelity.simulate.Push)
            tau += link_com_jacobian(model, push_link)(q).T @ p[-2:]
        rhs = ca.vertcat(v, model.forward_dynamics(q, v, tau))
        self.ode = ca.Function("fidelity_ode", [s, x, p], [dt * rhs], ["s", "x", "p"], ["ode"])
        # CVODES evaluates the ODE and its Jacobian thousands of times per interval: compiled, they
        # take about half the time of casadi's virtual machine (ocp.codegen caches the library on disk).
        none = ca.SX(0, 1)
        dae = self.dae = ca.Function("fidelity_dae", [s, x, ca.SX.sym("z", 0), p, ca.SX.sym("u", 0)],
                                     [dt * rhs, none, none, none], ca.dyn_in(), ca.dyn_out())
        if compiled:  # keyed by the ODE alone: its Jacobian (casadi's) is built only to be compiled
            group = Functions({"eval": dae.name(), "dae": dae.name(), "jac": f"jac_{dae.name()}"},
                              {"eval": lambda: self.dae, "dae": lambda: self.dae, "jac": self.dae.jacobian})
            derivation = ["dae is eval itself, jac is casadi's jacobian() of it"]
            dae = compile_functions({"fidelity": group}, fingerprints={"fidelity": derivation})["fidelity"]["dae"]
        options = {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_num_steps),
                   "disable_internal_warnings": True}
        self.integrator = ca.integrator("fidelity", "cvodes", dae, 0.0, 1.0, options)
        self.maps: dict[tuple[str, int], ca.Function] = {}  # by (integrator's name, N)
        self.radaus: dict[tuple[int, int], ca.Function] = {}  # by (steps, stages)

    def mapped(self, N: int, integrator: ca.Function | None = None) -> ca.Function:
        """``integrator`` (None: the CVODES one) over N intervals at once, on the machine's cores
        (each interval is independent)."""
        integrator = self.integrator if integrator is None else integrator
        key = (integrator.name(), N)
        if key not in self.maps:
            self.maps[key] = integrator.map(N, "thread", min(N, os.cpu_count() or 1))
        return self.maps[key]

    def radau(self, steps: int, stages: int) -> ca.Function:
        """The unit interval by ``steps`` equal steps of the ``stages``-stage Radau IIA method
        (casadi's collocation integrator: multiple shooting's implicit intervals by another
        implementation), with the inputs and outputs of the CVODES one."""
        key = (int(steps), int(stages))
        if key not in self.radaus:
            self.radaus[key] = ca.integrator(f"radau_{key[1]}_stages_{key[0]}_steps", "collocation", self.dae, 0.0,
                                             1.0, {"collocation_scheme": "radau", "interpolation_order": key[1],
                                                   "number_of_finite_elements": key[0]})
        return self.radaus[key]

    def run(self, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
        """One interval: the state (2 nq) at its end."""
        return np.array(self.integrator(x0=x0, p=p)["xf"]).ravel()


def simulator(model, force_points, rtol: float = 1e-8, atol: float = 1e-10,
              max_num_steps: int = MAX_NUM_STEPS, push_link: int | None = None, compiled: bool = True) -> Integrator:
    """The cached integrator of ``model`` with contact forces on ``force_points`` (indices).

    Its parameters are ``p = [u(0); u(1); contact parameters; dt]`` (2 nq + 5 values: the
    control at the interval's start and end, N m; :class:`ContactModel` values; the interval's
    length, s), followed by ``[F_x; F_y]`` (N), a force on the centre of mass of link
    ``push_link`` (an index into ``model.link_names``), when it is not None. ``compiled``: the
    ODE and its Jacobian as compiled C (:mod:`ocp.codegen`), else evaluated in casadi's virtual
    machine (no compiler needed).
    """
    key = (id(model), tuple(force_points), float(rtol), float(atol), int(max_num_steps), push_link, bool(compiled))
    if key not in _INTEGRATORS:
        _INTEGRATORS[key] = Integrator(model, tuple(force_points), rtol, atol, max_num_steps, push_link, compiled)
    return _INTEGRATORS[key]


def link_com_jacobian(model, link: int | str) -> ca.Function:
    """``J(q)`` (2 x nq) of link ``link``'s (index or name) centre of mass: its velocity is J v,
    and a force F on it adds the joint torques J^T F (:meth:`robot.Model.link_com_jacobian`)."""
    return model.links.jacobians[model.link_index(link)]


def link_com(model, link: int | str) -> ca.Function:
    """``c(q)`` (2,): link ``link``'s (index or name) centre of mass, m (:meth:`robot.Model.link_com`)."""
    return model.links.coms[model.link_index(link)]


def failure_reason(err: Exception, max_num_steps: int) -> str:
    """The last line of casadi's message, without its source location."""
    text = str(err).strip().splitlines()
    last = text[-1] if text else type(err).__name__
    last = last.split(": ", 1)[-1] if "cvodes_interface" in last else last
    return f"{last} (more than max_num_steps = {max_num_steps} steps)" if "TOO_MUCH_WORK" in last else last
