"""Direct multiple shooting with ERK4 or Radau IIA (thesis Section 2.2): the one place it lives.

States q, v at the N + 1 shooting nodes (the blocks q, v of the midpoint rule, so a solution of
one starts the other); torques u constant on each interval. On interval i the forward dynamics
(``Formulation.interval`` with ``a=None``: Pinocchio's ABA, or the closed form's symbolic solve)
are integrated from (q_i, v_i) by ``substeps`` steps of the classical Runge-Kutta method of
order 4 (the thesis's ERK4, each interval cut into n = ``substeps`` steps of dt / n), and the
continuity constraints x_{i+1} - F(x_i, u_i) = 0 (group ``continuity``, [q; v]) tie the nodes.

Contacts. Inside the integrator the contact forces always come from the contact law at the
state of each Runge-Kutta stage (the embedded formulation's forces: an explicit integrator has
no other force at its inner stages). With the augmented formulation the contact variables f
(N, n_forces, 2) are the forces at the start of each interval: tied there to the modelled
forces by the formulation's equality (``force_model``) and used in the path constraints at that
point (the foot constraint's hinge reaction and its accelerations, from the forward dynamics
with those forces); at a solution they equal the forces the integrator's first stage uses.

Path constraints (the task's input terms, e.g. the humanoid's foot constraint) hold at the start
of every interval, t_i; with ``path_at_substeps=True`` also at the start of every inner sub-step
(output ``<name>@substeps``, with the contact law's forces). Constraints of the state alone
(``Formulation.state``: the guard heights of inactive points) hold at the nodes, as in the
midpoint rule.

Costs. Every integrand, of the state alone (L_qd, L_yH) or with inputs (L_u, L_qdd), is
integrated over the interval by the same Runge-Kutta steps, as a quadrature state of the ERK4:
each sub-step of length delta = dt / n adds delta / 6 (L_1 + 2 L_2 + 2 L_3 + L_4), L_r the
integrand at the point (and time) of stage r. This is the thesis's l_i(s_i, w_i) of Problem 2.3;
the node stage carries no cost. L_qdd so integrates the true |a|^2 along the interval, contact
transients included, where the collocation schemes penalise the mean acceleration |dv / dt|^2
of each interval: by Jensen's inequality never more, and on coarse grids much less (its cost
converges to the same limit as O(h^2), ``tests/test_shooting.py``).

Stability. The explicit RK4 is stable for steps h with h |lambda| < 2.785 on the negative real
axis. The contact's friction law makes the humanoid's dynamics stiff (real eigenvalues down to
about -2900 1/s at the thesis's contact parameters), so each interval of 50 ms needs about 60
sub-steps: by default the scheme takes the fewest that keep every step within ``max_step``
(0.8 ms), settled from the task when the Problem is built (:meth:`MultipleShooting.for_task`).
The implicit Radau IIA method is stable at any step: one step per interval of 50 ms, chosen for
accuracy, and ``ocp.solve`` halves the intervals where that step is measured too inaccurate on
the solution that starts the shooting (``split_tol``).

Grids: ``nodes`` (t_0 ... t_N) and ``intervals``, whose times are the interval *start* times
t_0 ... t_N-1, where ``forces``, ``base_reaction`` and ``constraints`` are evaluated and where u_i
starts to act. :meth:`MultipleShooting.sample` interpolates q by cubic Hermite polynomials
between the nodes with v as their slopes, and v as those cubics' derivative (exact at the nodes;
without the model at hand it cannot re-run the integrator); interval blocks are held constant.

The pseudo-static phase of PS+D has no forward-dynamics form: it is solved with the midpoint
rule (``pseudo_static_scheme``), whose q, v, u and f blocks start this scheme.

Variable blocks, time-major: q (N+1, nq), v (N+1, nq), u (N, nq) and the contact
formulation's (N, ...) blocks (augmented: f (N, n_forces, 2), [F_t, F_n] last).
"""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np

from ocp.assembly import ImplicitStage, Layout, Stage
from ocp.contacts.embedded import Embedded
from ocp.transcriptions.common import cubic_hermite, interpolate, node_bounds, sample_times, stack, steps
from ocp.transcriptions.midpoint import Midpoint

NODES, INTERVALS = "nodes", "intervals"

#: Butcher tableau of the classical RK4: stage times (fractions of a step) and weights.
RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_B = (1 / 6, 1 / 3, 1 / 3, 1 / 6)

#: The integrators on offer and their longest step by default, s: the explicit RK4's from
#: stability (see :class:`MultipleShooting`), the implicit Radau IIA's from accuracy.
MAX_STEP = {"rk4": 8e-4, "radau": 5e-2}
RADAU_STAGES = 3  # Radau IIA of order 2 s - 1 = 5, stiffly accurate and L-stable
#: rad: ``ocp.solve`` halves each interval whose Radau IIA steps take the midpoint rule's solution that
#: starts the shooting further than this from CVODES (``MultipleShooting(split_tol=...)``).
SPLIT_TOL = 5e-4
#: Newton's method on the Radau stages: stop when the residual (N m) or the step is this small.
NEWTON = {"abstol": 1e-9, "abstolStep": 1e-12, "max_iter": 50}


def radau_tableau(stages: int) -> tuple[np.ndarray, np.ndarray]:
    """Stage times c (fractions of a step) and coefficients A of the Radau IIA method: collocation
    at the Radau points, A_rj the integral from 0 to c_r of the j-th Lagrange polynomial on c.
    Its weights are A's last row (c_s = 1: the end of the step is the last stage)."""
    c = np.array(ca.collocation_points(stages, "radau"))
    A = np.zeros((stages, stages))
    for j in range(stages):
        basis = np.poly1d([1.0])
        for m in range(stages):
            if m != j:
                basis *= np.poly1d([1.0, -c[m]]) / (c[j] - c[m])
        integral = np.polyint(basis)
        A[:, j] = integral(c) - integral(0.0)
    return c, A


class _Point:
    """The integrator's point Function and the (name, size, lower, upper) of its constraints."""

    def __init__(self, fn: ca.Function, constraints: list):
        self.fn, self.constraints = fn, constraints


class MultipleShooting:
    """Direct multiple shooting with ``substeps`` steps of ``integrator`` per interval.

    Parameters
    ----------
    substeps
        Integrator steps per shooting interval (the thesis's n); by default the fewest that keep
        every step within ``max_step``.
    max_step
        Longest integrator step, s, when ``substeps`` is not given; by default the integrator's
        own (:data:`MAX_STEP`). The explicit RK4 is stable only for steps h with h |lambda| <
        2.785 on the negative real axis; the smooth contact's friction (slope mu F_n / xdot_ref on
        a hand's effective mass) gives the humanoid's dynamics eigenvalues down to about -2900 1/s
        along the reference motions at the thesis's contact parameters (``benchmarks/shooting.py``),
        hence h < 0.97 ms: 0.8 ms leaves a margin. Softer contact (larger xdot_ref, smaller kappa)
        allows longer steps. The Radau IIA method is stable for any step, so its default is set by
        accuracy: one step per interval of 50 ms, with the intervals where it is too inaccurate
        halved (``split_tol``).
    path_at_substeps
        Also impose the path constraints at the start of every inner sub-step.
    integrator
        ``"rk4"``, the classical explicit Runge-Kutta method (the thesis's ERK4), or ``"radau"``,
        the implicit 3-stage Radau IIA method (order 5), its stages solved by Newton's method
        inside the interval's Functions.
    split_tol
        Radau IIA (default :data:`SPLIT_TOL`, rad): when ``ocp.solve`` starts the shooting from
        the midpoint rule's solution (:func:`ocp.strategies.coarse.scheme_start`), it first halves
        every interval whose steps, from that solution's state and torques there, land further
        than this from CVODES (:func:`ocp.fidelity.radau_errors`). One step per 50 ms interval
        re-integrated the humanoid's plans within 0.12 to 1.4 mrad, the worst where contacts make
        the motion fast; with those intervals halved, within 1 mrad on all four tasks
        (``benchmarks/shooting.py``). None: never (the grid as given).
    """

    name = "multiple_shooting"
    parameters = {"dt": 1}
    pseudo_static_scheme = "midpoint"
    #: ``ocp.solve`` starts the dynamic phase from this scheme's dynamic solution (its pseudo-static
    #: phase too): far fewer iterations than from the pseudo-static one (ocp.strategies.coarse).
    dynamic_start_scheme = "midpoint"
    #: Where an RK4 interval's graph calls Functions instead of inlining them: "substep" (one call
    #: per ERK4 step), "point" (per dynamics evaluation) or "inline" (one flat graph).
    calls = "substep"

    def __init__(self, substeps: int | None = None, max_step: float | None = None, path_at_substeps: bool = False,
                 *, integrator: str = "radau", split_tol: float | None | str = "default"):
        if integrator not in MAX_STEP:
            raise ValueError(f"unknown integrator {integrator!r}; choose one of {', '.join(MAX_STEP)}")
        if split_tol == "default":  # the explicit RK4's steps, set by stability, are far more accurate
            split_tol = SPLIT_TOL if integrator == "radau" else None
        if split_tol is not None and (integrator != "radau" or isinstance(split_tol, bool)
                                      or not isinstance(split_tol, (int, float)) or not 0 < split_tol < np.inf):
            raise ValueError(f"split_tol must be a positive angle in rad or None, for the radau integrator; got "
                             f"{split_tol!r} for {integrator}")
        self.split_tol = None if split_tol is None else float(split_tol)
        if substeps is not None and (not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool)
                                     or substeps < 1):
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        max_step = MAX_STEP[integrator] if max_step is None else max_step
        if isinstance(max_step, bool) or not isinstance(max_step, (int, float)) or not 0 < max_step < np.inf:
            raise ValueError(f"max_step must be a positive time in s, got {max_step!r}")
        self.integrator = integrator
        self.substeps = None if substeps is None else int(substeps)
        self.max_step, self.path_at_substeps = float(max_step), bool(path_at_substeps)

    @property
    def key(self) -> tuple:
        """What distinguishes the NLPs this scheme builds."""
        return (self.name, self.integrator, self.substeps, self.path_at_substeps)

    @property
    def options(self) -> dict:
        return {"integrator": self.integrator, "substeps": self.substeps, "max_step": self.max_step,
                "path_at_substeps": self.path_at_substeps, "split_tol": self.split_tol}

    def __repr__(self) -> str:
        return (f"MultipleShooting(substeps={self.substeps}, max_step={self.max_step}, "
                f"path_at_substeps={self.path_at_substeps}, integrator={self.integrator!r}, split_tol={self.split_tol})")

    @staticmethod
    def _longest_interval(task) -> float:
        return float(task.T * np.max(np.diff(task.nodes)))

    def for_task(self, task) -> "MultipleShooting":
        """This scheme with its sub-steps settled for ``task``: given, or the fewest that keep
        every step of its longest interval within ``max_step``."""
        if self.substeps is not None:
            return self
        settled = copy.copy(self)
        settled.substeps = max(int(np.ceil(self._longest_interval(task) / self.max_step - 1e-9)), 1)
        settled.settled = True
        return settled

    #: Whether the sub-steps were settled from ``max_step`` (given ones are the user's choice).
    settled = False

    def check(self, task) -> None:
        """Refuses a task whose longest interval needs longer steps than the settled sub-steps
        allow (a longer T than the one built for)."""
        step = self._longest_interval(task) / self.substeps
        if self.settled and step > self.max_step * (1 + 1e-9):
            why = ("explicit RK4 turns unstable on the stiff contact" if self.integrator == "rk4"
                   else "longer Radau IIA steps are less accurate")
            raise ValueError(f"multiple_shooting: T = {task.T:g} s gives Runge-Kutta steps of "
                             f"{1000 * step:.3g} ms, longer than max_step = {1000 * self.max_step:.3g} ms with "
                             f"{self.substeps} sub-steps ({why}): build a Problem for this T, or give substeps")

    def parameter_values(self, task) -> dict:
        return {"dt": task.T / task.N}

    #: The midpoint rule's blocks, so that a solution of one starts the other.
    layout = Midpoint.layout

    @staticmethod
    def times(grid: str, t_nodes: np.ndarray) -> np.ndarray:
        """Node times, or the start time of each interval."""
        return t_nodes if grid == NODES else t_nodes[:-1]

    # -- the NLP's pieces -----------------------------------------------------------------------

    def stages(self, form, layout: Layout) -> list[Stage]:
        if self.substeps is None:
            return self.for_task(form.task).stages(form, layout)
        N, nq = layout.sizes["q"][0] - 1, form.model.nq
        nodes, h = steps(form.task, N)
        index = layout.unpack(np.arange(layout.n_variables))
        # The integrator's forces: the contact law at the state, whatever the NLP's formulation.
        law = copy.copy(form)
        law.contact = Embedded()

        # The interval: z = [q_i, q_i+1, v_i, v_i+1, u_i, contact variables_i], d = [t_i / T, h_i].
        q0, q1, v0, v1, u = (ca.SX.sym(s, nq) for s in ("q0", "q1", "v0", "v1", "u"))
        variables = form.variables()
        s0, hs = ca.SX.sym("s"), ca.SX.sym("h")

        # At the start: the path constraints, with the formulation's own forces.
        start = form.interval(q0, v0, None, u, variables, s0)

        names = [t.name for t in form.task.costs]
        point = self._point_function(form, law, names)
        integrate = self._rk4 if self.integrator == "rk4" else self._radau
        q, v, costs, inner, implicit = integrate(form, law, point, names, (q0, v0, q1, v1), u, s0, hs, N)
        costs = dict(zip(names, ca.vertsplit(costs))) if names else {}

        rows = [("continuity", ca.vertcat(q1 - q, v1 - v), 0.0, 0.0)] + list(start["constraints"])
        substep_rows = []
        if self.path_at_substeps and inner:  # the task's terms (the formulation's equalities live at t_i only)
            offset = 0
            for name, size, lower, upper in point.constraints:
                substep_rows.append((f"{name}@substeps", ca.vertcat(*[c[offset:offset + size] for c in inner]),
                                     np.tile(lower, len(inner)), np.tile(upper, len(inner))))
                offset += size
        g, lbg, ubg = stack(rows + substep_rows)
        cost_outputs = {f"cost:{k}": costs[k] for k in names}
        # One graph for constraints and cost: the stages' kinematics, evaluated by the contact law
        # and by the cost terms alike, are shared (the Hessian shrinks by a quarter).
        g, cost = ca.cse([g, sum(cost_outputs.values()) if cost_outputs else ca.SX(0)])
        outputs = {**{r[0]: r[1] for r in rows + substep_rows}, **cost_outputs, "forces": start["forces"],
                   "modelled": start["modelled"], "base_reaction": start["base_reaction"]}
        var_index = [index[name].reshape(N, -1) for name in variables]
        interval = (ImplicitStage if implicit else Stage)(
            name="interval", z=ca.vertcat(q0, q1, v0, v1, u, *[ca.vec(x) for x in variables.values()]),
            p=form.p, d=ca.vertcat(s0, hs), g=g, c=cost,
            index=np.hstack([index["q"][:-1], index["q"][1:], index["v"][:-1], index["v"][1:], index["u"],
                             *var_index]).T,
            data=np.vstack([nodes[:-1], h]),
            lbg=lbg[:, None].repeat(N, axis=1), ubg=ubg[:, None].repeat(N, axis=1), outputs=outputs, grid=INTERVALS,
            **implicit,
        )

        # The node: z = [q_k, v_k], d = t_k / T; constraints of the state alone, no cost.
        qn, vn, sn = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("s")
        _, node_rows = form.state(qn, vn, sn)
        g, lbg, ubg = node_bounds(node_rows, N)  # the fixed end postures need not meet some
        node = Stage(
            name="node", z=ca.vertcat(qn, vn), p=form.p, d=sn, g=g, c=ca.SX(0),
            index=np.hstack([index["q"], index["v"]]).T, data=nodes[None, :],
            lbg=lbg, ubg=ubg, outputs={r[0]: r[1] for r in node_rows}, grid=NODES,
        )
        return [interval, node]

    def _rk4(self, form, law, point, names, nodes, u, s0, hs, N):
        """The interval from nodes[:2] = (q0, v0) by ``substeps`` ERK4 steps: the end state, the
        costs' integrals, the input constraints at the start of each inner step, and no hidden
        unknowns."""
        (q0, v0, _, _), n = nodes, self.substeps
        dt, ds = form.params["dt"] * hs, hs / N  # this interval's length, s and as a fraction of T
        step_fn = self._substep_function(form, point, names, u)
        costs, inner = ca.SX.zeros(len(names)), []
        q, v = q0, v0
        for j in range(n):
            q, v, increment, at_start = step_fn(q, v, s0 + ds * j / n if j else s0, dt / n, ds / n)
            costs += increment
            if j:
                inner.append(at_start)
        return q, v, costs, inner, {}

    def _radau(self, form, law, point, names, nodes, u, s0, hs, N):
        """The interval from nodes = (q0, v0, q1, v1) by ``substeps`` Radau IIA steps, in the stage
        accelerations k (nq per stage and step, the hidden unknowns): the end state, the costs'
        integrals, the input constraints at the start of each inner step, and the stages'
        residual for Newton.

        On a step of length delta from (q, v), with c, A the tableau, stage r has
        V_r = v + delta sum_j A_rj k_j and Q_r = q + delta c_r v + delta^2 sum_j (A^2)_rj k_j
        (the velocities' own stages substituted), and its residual is the inverse dynamics with
        the contact law's forces, ID(Q_r, V_r, k_r) - u - tau_contact(Q_r, V_r): regular in k
        (the mass matrix, plus delta times the contact's damping). The step ends at the last stage
        (c_s = 1), and each cost adds delta sum_r A_sr L(Q_r, V_r, k_r).

        Newton starts from the accelerations of the cubic through both nodes (their states and
        velocities): from the forward dynamics at the start instead, its line search stalled on
        some intervals of 50 ms (the tanh friction law), measured on the midpoint rule's plans."""
        (q0, v0, q1, v1), nq, n = nodes, form.model.nq, self.substeps
        c, A = radau_tableau(RADAU_STAGES)
        A2, S = A @ A, RADAU_STAGES
        dt, ds = form.params["dt"] * hs, hs / N
        delta = dt / n
        stage_fn = self._stage_function(form, law, names)
        k = ca.SX.sym("k", nq * S * n)
        residuals, costs, inner, guess = [], ca.SX.zeros(len(names)), [], []
        q, v = q0, v0
        for j in range(n):
            if j:
                inner.append(point.fn(q, v, u, form.p, s0 + ds * j / n)[2])
            K = ca.reshape(k[j * S * nq:(j + 1) * S * nq], nq, S)
            stages = []
            for r in range(S):
                Vr = v + delta * ca.mtimes(K, ca.DM(A[r]))
                Qr = q + delta * c[r] * v + delta ** 2 * ca.mtimes(K, ca.DM(A2[r]))
                residual, integrands = stage_fn(Qr, Vr, K[:, r], u, form.p, s0 + ds * (j + c[r]) / n)
                residuals.append(residual)
                costs += delta * A[S - 1, r] * integrands
                stages.append((Qr, Vr))
                tau = (j + c[r]) / n  # the cubic Hermite's second derivative there
                guess.append(((12 * tau - 6) * q0 + (6 * tau - 4) * dt * v0 + (6 - 12 * tau) * q1
                              + (6 * tau - 2) * dt * v1) / dt ** 2)
            q, v = stages[-1]
        return q, v, costs, inner, {"k": k, "r": ca.vertcat(*residuals), "guess": ca.vertcat(*guess),
                                    "newton": dict(NEWTON)}

    def _stage_function(self, form, law, names: list[str]) -> ca.Function:
        """(q, v, a, u, p, s) -> (the inverse dynamics' residual with the contact law's forces, the
        cost integrands in ``names`` order) at one stage of an implicit step."""
        nq = form.model.nq
        q, v, a, uu, s = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("a", nq), ca.SX.sym("u", nq), ca.SX.sym("s")
        at = law.interval(q, v, a, uu, {}, s)
        integrands = {**form.state(q, v, s)[0], **at["costs"]}
        return ca.Function("ms_stage", [q, v, a, uu, form.p, s],
                           [at["dynamics"], ca.vertcat(*[integrands[k] for k in names]) if names else ca.SX(0, 1)],
                           ["q", "v", "a", "u", "p", "s"], ["residual", "integrands"])

    def _point_function(self, form, law, names: list[str]) -> _Point:
        """(q, v, u, p, s) -> (a, cost integrands in ``names`` order, the task's input
        constraints) at one point of the integrator, with the contact law's forces."""
        nq = form.model.nq
        q, v, uu, s = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("u", nq), ca.SX.sym("s")
        at = law.interval(q, v, None, uu, {}, s)
        integrands = {**form.state(q, v, s)[0], **at["costs"]}
        rows = at["constraints"]
        fn = ca.Function("ms_point", [q, v, uu, form.p, s],
                         [at["a"], ca.vertcat(*[integrands[k] for k in names]) if names else ca.SX(0, 1),
                          stack(rows)[0]], ["q", "v", "u", "p", "s"], ["a", "integrands", "constraints"],
                         {"never_inline": self.calls == "point"})
        return _Point(fn, [(r[0], r[1].numel(), r[2], r[3]) for r in rows])

    def _substep_function(self, form, point: _Point, names: list[str], u):
        """(q, v, s, delta, ds) -> (q+, v+, the cost's increments, the input constraints at
        (q, v)): one ERK4 step of length delta (s), ds (fraction of T), with u and p fixed."""
        nq = form.model.nq
        q, v, uu, s = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("u", nq), ca.SX.sym("s")
        delta, ds = ca.SX.sym("delta"), ca.SX.sym("ds")
        kq, kv, increment, at_start = [], [], ca.SX.zeros(len(names)), None
        for r, (c, b) in enumerate(zip(RK4_C, RK4_B)):
            ql, vl, sl = (q, v, s) if r == 0 else (q + c * delta * kq[-1], v + c * delta * kv[-1], s + c * ds)
            a, integrands, constraints = point.fn(ql, vl, uu, form.p, sl)
            at_start = constraints if r == 0 else at_start
            kq.append(vl)
            kv.append(a)
            increment += b * delta * integrands
        q_next = q + delta * sum(b * k for b, k in zip(RK4_B, kq))
        v_next = v + delta * sum(b * k for b, k in zip(RK4_B, kv))
        fn = ca.Function("ms_substep", [q, v, uu, form.p, s, delta, ds], [q_next, v_next, increment, at_start],
                         ["q", "v", "u", "p", "s", "delta", "ds"], ["q_next", "v_next", "increment", "constraints"],
                         {"never_inline": self.calls == "substep"})
        return lambda q, v, s, delta, ds: fn(q, v, u, form.p, s, delta, ds)

    #: As the midpoint rule: joint bounds on every node, the ends fixed; the linear guess of 4.1.4.
    bounds = Midpoint.bounds
    initial_guess = Midpoint.initial_guess

    # -- reading a solution ---------------------------------------------------------------------

    def sample(self, values: dict[str, np.ndarray], grids: dict[str, str], t_nodes: np.ndarray, t) -> dict:
        """Values at times ``t``.

        With both q and v given: q by the cubic Hermite polynomial of (q_i, v_i, q_i+1, v_i+1)
        on each interval, v by its derivative (both exact at the nodes). Without v (the Result
        passes only the names asked for) q, and any other node block (points), are interpolated
        linearly. Interval blocks are held constant over their interval.
        """
        t, interval = sample_times(t, t_nodes)
        hermite = "q" in values and "v" in values and grids.get("q") == NODES and grids.get("v") == NODES
        out = {}
        if hermite:
            out["q"], out["v"] = cubic_hermite(values["q"], values["v"], t_nodes, t, interval)
        for name, array in values.items():
            if name in out:
                continue
            if grids[name] == NODES:
                out[name] = interpolate(array, t_nodes, t)
            else:
                out[name] = array[interval]
        return {name: out[name] for name in values}
