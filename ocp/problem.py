"""A parametric problem: built once, solved many times with new numbers.

``Problem(task, ...)`` fixes the structure (the model, the task's terms and contacts, N, the
transcription, the contact formulation, the policy for non-active points); ``solve(...)``
takes new weights, contact and foot parameters, horizon and end postures as the NLP's named
parameters and bounds, and rebuilds nothing. The built NLPs and their Ipopt solvers are cached
in the process by structure, so a second Problem of the same structure is free too.
"""

from __future__ import annotations

import inspect
import signal
import threading
import time
from dataclasses import dataclass, field, fields, replace

import casadi as ca
import numpy as np

import robot
from ocp import budget as budgeting
from ocp import progress as progressing
from ocp.assembly import BlockNLP, Layout, Stage
from ocp.codegen import compile_functions
from ocp.contacts import formulation as contact_formulation
from ocp.formulation import Formulation, check_policy, check_task, joint_bounds, limit_bounds
from ocp.result import Phase, Result, versions
from ocp.tasks import Task
from ocp.transcriptions import scheme_key, scheme_options
from ocp.transcriptions import transcription as make_transcription
from robot.contact import ContactModel

#: Ipopt settings used unless overridden: exact Hessian, MUMPS (the casadi wheel has no HSL).
IPOPT_DEFAULTS = {
    "linear_solver": "mumps",
    "max_iter": 3000,
    "tol": 1e-8,
    "mu_strategy": "monotone",  # measured: fewer and cheaper iterations than "adaptive" here
    # The fixed ends' bound multipliers cost casadi a second gradient per iteration; nothing needs them.
    "fixed_variable_treatment": "make_parameter_nodual",
}
LINEAR_SOLVERS = ("mumps", "spral")  # what the casadi wheel's Ipopt has

#: Extra Ipopt settings for the dynamic stage when it starts from the pseudo-static primal and
#: dual solution (the thesis's future-work item of Chapter 6): keep the start, small barrier.
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}

#: ``solve(coarse="auto")``: grids longer than this start from a coarse solve on a tenth of their
#: intervals (at N = 2000 the pseudo-static phase from the linear guess diverges; N = 1000 converges).
COARSE_ABOVE = 1000
#: What the full dynamics on a grid of more than COARSE_ABOVE intervals take from the coarse solve:
#: its motion and torques, not its contact forces, which come from the contact law along that
#: motion instead. The coarse grid's forces, interpolated, disagree with the law at the fine
#: grid's states (it is exponential in the height): at N = 2000 the closed-form backend then did not
#: converge in 500 iterations; from the law's forces it converged in 278, Pinocchio's in 170 (254
#: from the interpolated ones), both to the same optimum (benchmarks/long_grid.py).
FROM_COARSE = ("q", "v", "u")
#: Backends refused on grids of more than COARSE_ABOVE intervals, and why (benchmarks/long_grid.py).
LONG_GRID_REFUSED = {"lagrange": "at N = 2000 its full dynamics ran 500 iterations from the coarse start without "
                                 "converging (equations violated by 12), where the other two backends converge"}
DEFECT_TOL = 1e-6  # largest equality residual a valid solution may keep
MARGIN_TOL = 1e-6  # largest violation of an inequality a valid solution may keep
PENETRATION_TOL = 1e-3  # m: deepest a point without an active contact may go into the ground


@dataclass
class NLP:
    """One built NLP: its formulation, layout, pieces, assembled derivatives and solvers."""

    form: Formulation
    scheme: object
    layout: Layout
    stages: list[Stage]
    block: BlockNLP
    readouts: dict[str, ca.Function]
    modelled: ca.Function  # the contact model's forces on every interval, for initial guesses
    build_time: float
    solvers: dict = field(default_factory=dict)
    progress: progressing.Progress | None = None  # a long phase's progress lines

    def readout(self, x: np.ndarray, p: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
        """Every stage's named outputs at ``x``: {stage: {output: (count, ...) array}}."""
        out = {}
        for stage in self.stages:
            values = self.readouts[stage.name](x[stage.index], p[:self.form.spec.size], stage.data)  # not budgets'
            values = values if isinstance(values, (list, tuple)) else [values]
            out[stage.name] = {k: np.array(v).T for k, v in zip(self.readouts[stage.name].name_out(), values)}
        return out

    def solver(self, options: dict, name: str) -> ca.Function:
        key = repr(sorted(options["ipopt"].items()))
        if key not in self.solvers:
            quiet = not options["ipopt"].get("print_level")  # Ipopt's own lines show the progress otherwise
            shown = {"iteration_callback": self.progress} if self.progress is not None and quiet else {}
            self.solvers[key] = ca.nlpsol(name, "ipopt", self.block.problem, {**options, **self.block.options, **shown})
        return self.solvers[key]


_CACHE: dict[tuple, NLP] = {}
_MODELS: dict[int, robot.Model] = {}  # keeps the models of cached NLPs alive, so ids stay unique


def structure(task: Task) -> tuple:
    """What a Task fixes in the NLP's shape: a new value of anything else is a parameter."""
    return (task.N, task.grid, len(task.start), task.contacts, task.ground, tuple(t.structure() for t in task.terms))


def _build(model, task, scheme, contacts, inactive, pseudo_static, compiled, parallel, log, budgets=0) -> NLP:
    t0 = time.perf_counter()
    form = Formulation(model, task, contacts, inactive, pseudo_static, scheme.parameters)
    variables = form.contact.variables(form.points.n_forces)
    layout = scheme.layout(model.nq, task.N, variables)
    stages = scheme.stages(form, layout)
    functions = {stage.name: stage.functions() for stage in stages}
    if compiled:
        functions = compile_functions(functions, log=log)
    block = BlockNLP(layout.n_variables, form.spec.size, stages, functions, parallel=parallel, budgets=budgets,
                     weights=budgeting.weight_indices(form) if budgets else ())
    readouts = {stage.name: stage.readout() for stage in stages}
    modelled = next(stage.readout(["modelled"]) for stage in stages if "modelled" in stage.outputs)
    progress = (progressing.Progress(f"progress_{len(_CACHE)}", layout.n_variables, block.ng)
                if layout.n_variables > progressing.VARIABLES else None)
    return NLP(form, scheme, layout, stages, block, readouts, modelled, time.perf_counter() - t0, progress=progress)


def check_ipopt(options: dict) -> dict:
    for key, value in options.items():
        if not isinstance(key, str) or not isinstance(value, (str, int, float)) or isinstance(value, bool):
            raise ValueError(f"Ipopt option {key!r} must be a string, integer or float, got {value!r}")
    solver = options.get("linear_solver", "mumps")
    if solver not in LINEAR_SOLVERS:
        raise ValueError(f"Ipopt linear_solver {solver!r} is not available: the casadi wheel's Ipopt has "
                         f"{' and '.join(LINEAR_SOLVERS)} (the HSL solvers are not shipped)")
    return dict(options)


class Problem:
    """A task's NLP, built once per structure and solved with new parameter values.

    Parameters
    ----------
    task
        A benchmark name or a :class:`~ocp.tasks.Task`: its structure (terms, contacts, N) and
        default values.
    backend
        Dynamics backend of the humanoid, ignored when ``model`` is given.
    transcription
        The scheme (``ocp.transcriptions``): a name (``"midpoint"``, ``"hermite_simpson"``,
        ``"multibody"``, ``"multiple_shooting"``) or a scheme built with options, e.g.
        ``MultipleShooting(substeps=64)``.
    contacts
        ``"embedded"`` (forces inside the equations of motion) or ``"augmented"`` (forces as NLP
        variables tied to the contact model, Section 5.2.2).
    inactive
        Non-active points: ``"minimal"`` ignores them (M1), ``"all"`` gives every point a contact
        force (M2), ``"guard"`` keeps them above the ground (M3), Section 5.3.
    model
        A :class:`robot.Model` to use instead of the humanoid.
    compiled
        Generate C for the per-piece derivatives and compile it once (cached on disk);
        otherwise evaluate them in casadi's virtual machine.
    parallel
        Threads evaluating the pieces (casadi's map with "thread").
    ipopt
        Extra Ipopt options.
    verbose
        Print Ipopt's iteration log.
    budgets
        Rows bounding totals of cost terms over the horizon (:mod:`ocp.budget`), built into the
        dynamic phase; each solve then gives that many ``budget=[Budget(...), ...]``.
    """

    def __init__(self, task: str | Task, backend: str = robot.DEFAULT_BACKEND, transcription="midpoint",
                 contacts: str = "augmented", inactive: str = "minimal", model: robot.Model | None = None,
                 compiled: bool = True, parallel: int = 1, ipopt: dict | None = None, verbose: bool = False,
                 budgets: int = 0):
        if isinstance(task, str):
            from ocp.humanoid import humanoid_task

            task = humanoid_task(task)
        if not isinstance(task, Task):
            raise ValueError(f"task must be a task name or an ocp.Task, got {type(task).__name__}")
        self.model = model or robot.humanoid(backend)
        if self.model.backend in LONG_GRID_REFUSED and task.N > COARSE_ABOVE:
            raise ValueError(f"the {self.model.backend} backend takes at most {COARSE_ABOVE} intervals, not {task.N}: "
                             f"{LONG_GRID_REFUSED[self.model.backend]}; use backend='pinocchio' (the default) or "
                             "'closed_form'")
        self.task = task
        self.scheme = make_transcription(transcription)
        if hasattr(self.scheme, "for_task"):  # options the scheme settles from the task (sub-steps)
            self.scheme = self.scheme.for_task(task)
        contact_formulation(contacts)  # names an unknown one before anything is built
        check_policy(inactive)
        check_task(self.model, task)
        self.contacts, self.inactive, self.compiled, self.parallel = contacts, inactive, compiled, parallel
        self.ipopt = check_ipopt(ipopt or {})
        self.budgets = budgeting.check_count(budgets)
        self.verbose = verbose

    def layout(self) -> Layout:
        """The NLP's variable blocks, without building it."""
        form = Formulation(self.model, self.task, self.contacts, self.inactive, False, self.scheme.parameters)
        return self.scheme.layout(self.model.nq, self.task.N, form.contact.variables(form.points.n_forces))

    def scheme_of(self, pseudo_static: bool):
        """The scheme of a phase: a scheme without a pseudo-static form names the one that solves
        that phase for it (``pseudo_static_scheme``)."""
        if pseudo_static and getattr(self.scheme, "pseudo_static_scheme", None):
            return make_transcription(self.scheme.pseudo_static_scheme)
        return self.scheme

    def _key(self, pseudo_static: bool) -> tuple:
        return (id(self.model), structure(self.task), scheme_key(self.scheme_of(pseudo_static)), self.contacts,
                self.inactive, pseudo_static, self.compiled, self.parallel, 0 if pseudo_static else self.budgets)

    def nlp(self, pseudo_static: bool) -> NLP:
        """The built NLP of one phase, from the process-wide cache when its structure was built."""
        key = self._key(pseudo_static)
        if key not in _CACHE:
            _MODELS[id(self.model)] = self.model
            _CACHE[key] = _build(self.model, self.task, self.scheme_of(pseudo_static), self.contacts, self.inactive,
                                 pseudo_static, self.compiled, self.parallel, log=print if self.verbose else None,
                                 budgets=0 if pseudo_static else self.budgets)
        return _CACHE[key]

    def with_values(self, weights=None, contact: ContactModel | None = None, foot=None, start=None, goal=None,
                    T: float | None = None, q_lower=None, q_upper=None) -> Task:
        """The task with new parameter values; its structure stays the one built."""
        task = self.task
        if weights is not None:
            task = task.with_weights(weights)
        if foot is not None:  # every term that has feet takes the new ones
            task = replace(task, constraints=tuple(
                replace(t, foot=foot) if "foot" in {f.name for f in fields(t)} else t for t in task.constraints))
        changes = {k: v for k, v in (("contact", contact), ("start", start), ("goal", goal), ("T", T),
                                     ("q_lower", q_lower), ("q_upper", q_upper)) if v is not None}
        return replace(task, **changes) if changes else task

    def solve(self, weights=None, contact: ContactModel | None = None, foot=None, start=None, goal=None,
              T: float | None = None, q_lower=None, q_upper=None, initial_guess: Result | None = None,
              warm_start: bool = False, pseudo_static: bool = True, task: Task | None = None,
              fidelity: bool = True, refine: float | None = None, max_intervals: int = 1000,
              budget=None, start_velocity=None, goal_velocity=None, goal_node: int | None = None,
              iterate: dict | None = None, clock=None, coarse: int | str | None = "auto") -> Result:
        """Solve with new values (each None keeps the task's) and return a :class:`Result`.

        Parameters
        ----------
        weights
            {cost term name: weight} or :class:`ocp.humanoid.Weights`.
        contact, foot
            Smooth-contact parameters; feet of the task's foot constraint.
        start, goal, T, q_lower, q_upper
            End postures (rad), horizon (s), joint bounds (rad).
        initial_guess
            A Result of the same N to start from, instead of the linear interpolation, or
            {block name: time-major array} (``q`` and ``v``, say; the other blocks as usual).
        warm_start
            Start the dynamic stage of PS+D from the pseudo-static multipliers as well as its
            primal solution, with a small initial barrier parameter.
        pseudo_static
            Solve first without inertial terms and start the full dynamics from it (PS+D).
        task
            A whole Task of the same structure, instead of the changes above.
        fidelity
            Re-integrate every interval with CVODES and report the errors in
            ``validation["fidelity"]`` (:mod:`ocp.fidelity`); off saves its time when re-planning.
        refine, max_intervals
            Refine the grid until every interval's re-integration error is within ``refine`` rad,
            with at most ``max_intervals`` intervals (:mod:`ocp.refine`).
        budget
            One :class:`ocp.budget.Budget` per budget row the Problem was built with.
        start_velocity, goal_velocity, goal_node
            A start and a goal that are not at rest (rad/s, (nq,)); the goal reached at node
            ``goal_node`` and held to the last node (re-planning, :mod:`ocp.mpc`; schemes whose
            ``bounds`` take them: the midpoint rule).
        iterate
            {"x", "lam_x", "lam_g"}: the dynamic phase's primal-dual start (flat NLP vectors of
            ``self.nlp(False)``, e.g. a previous solve's shifted ``result.iterate``), with the
            :data:`WARM_START` settings. Every Result has ``result.iterate`` (the last phase's
            point; kept in memory only).
        clock
            (s0, scale): the time-varying terms read s0 + scale t / T (a re-plan over part of a
            task, :mod:`ocp.mpc`); for a scheme built with ``clock=True``.
        coarse
            Intervals of a coarse grid to solve first (PS+D or D as ``pseudo_static`` says, a
            Problem of the same kind), its solution sampled onto this grid to start the full
            dynamics here (D): on long grids the pseudo-static phase from the linear guess
            diverges (N = 2000); the coarse phases lead the Result's phases. On a grid of more than
            :data:`COARSE_ABOVE` intervals the full dynamics start from the blocks of
            :data:`FROM_COARSE` only. "auto" (default):
            N // 10 on a uniform grid of more than :data:`COARSE_ABOVE` intervals started from the
            linear guess (no initial_guess, task, moving ends, iterate, clock, budgets or warm_start,
            which a coarse start refuses, and no refine), else none; None: none.
        """
        # A coarse start begins from the linear guess of the task's own values, so it takes none of these.
        given = [name for name, value in (("initial_guess", initial_guess), ("task", task),
                                          ("start_velocity", start_velocity), ("goal_velocity", goal_velocity),
                                          ("goal_node", goal_node), ("iterate", iterate), ("clock", clock))
                 if value is not None] + (["warm_start"] if warm_start else []) + (["budgets"] if self.budgets else [])
        if coarse == "auto":
            long = self.task.grid is None and self.task.N > COARSE_ABOVE
            coarse = self.task.N // 10 if long and not given and refine is None else None
        if coarse is not None:
            if given:
                raise ValueError(f"coarse starts from the linear guess of the task's own values: it takes none of "
                                 f"{', '.join(given)}")
            return self._from_coarse(coarse, weights=weights, contact=contact, foot=foot, start=start, goal=goal,
                                     T=T, q_lower=q_lower, q_upper=q_upper, pseudo_static=pseudo_static,
                                     fidelity=fidelity, refine=refine, max_intervals=max_intervals)
        moving = {k: v for k, v in (("start_velocity", start_velocity), ("goal_velocity", goal_velocity),
                                    ("goal_node", goal_node)) if v is not None}
        if refine is not None and (moving or iterate is not None):
            raise ValueError("refine does not take start_velocity, goal_velocity, goal_node or iterate")
        if moving and "start_velocity" not in inspect.signature(self.scheme.bounds).parameters:
            raise ValueError(f"the {self.scheme.name} transcription does not take {', '.join(moving)}")
        if refine is not None and self.budgets:
            raise ValueError("refine does not take budgets: refine without them, or solve the refined task")
        if refine is not None:
            from ocp.refine import refine as refined

            return refined(self, refine, max_intervals=max_intervals, log=print if self.verbose else None,
                           weights=weights, contact=contact, foot=foot, start=start, goal=goal, T=T,
                           q_lower=q_lower, q_upper=q_upper, initial_guess=initial_guess, warm_start=warm_start,
                           pseudo_static=pseudo_static, task=task)
        t_start = time.perf_counter()
        if task is None:
            task = self.with_values(weights, contact, foot, start, goal, T, q_lower, q_upper)
        elif structure(task) != structure(self.task):
            raise ValueError(f"task {task.name!r} has another structure than the built one: build a new Problem")
        check_task(self.model, task)
        if hasattr(self.scheme, "check"):
            self.scheme.check(task)
        if initial_guess is not None and not isinstance(initial_guess, (Result, dict)):
            raise ValueError(f"initial_guess must be a Result, a dict of blocks or None, got {type(initial_guess).__name__}")
        known = initial_guess.blocks() if isinstance(initial_guess, Result) else initial_guess
        if known is not None:
            if np.ndim(known.get("q")) != 2:
                raise ValueError("initial_guess must hold the joint angles 'q', shape (N + 1, nq)")
            if np.shape(known["q"])[0] != task.N + 1:
                raise ValueError(f"initial_guess has {np.shape(known['q'])[0] - 1} intervals, the problem {task.N}")
        lower, upper = joint_bounds(self.model, task)
        options = {"transcription": self.scheme.name, "transcription_options": scheme_options(self.scheme),
                   "contacts": self.contacts, "inactive": self.inactive,
                   "pseudo_static": pseudo_static, "warm_start": warm_start, "N": task.N, "T": task.T,
                   "ipopt": {**IPOPT_DEFAULTS, **self.ipopt}, "compiled": self.compiled}
        options.update({k: np.asarray(v).tolist() for k, v in moving.items()})  # a re-plan says where it started

        phases, x, duals, nlp, sol, previous = [], None, None, None, None, None
        kinds = [("pseudo_static", True), ("dynamic", False)] if pseudo_static else [("dynamic", False)]
        for name, static in kinds:
            t0 = time.perf_counter()
            cached = self._key(static) in _CACHE
            nlp = self.nlp(static)
            if iterate is not None and not static:  # a previous solve's primal-dual point (ocp.mpc)
                duals = {"lam_x0": iterate["lam_x"], "lam_g0": iterate["lam_g"]}
            ipopt = {**WARM_START, **self.ipopt} if duals is not None else self.ipopt
            solver = nlp.solver(_solver_options(self.verbose, ipopt), f"{task.name}_{name}")
            scheme = nlp.scheme
            values = scheme.parameter_values(task)
            if clock is not None:
                if "clock" not in values:
                    raise ValueError(f"clock needs a scheme built with clock=True, not {scheme.name} without it")
                values["clock"] = tuple(float(c) for c in clock)
            p = nlp.form.spec.pack(nlp.form.parameter_values(task, values))
            extra, lbg, ubg = budgeting.values(nlp.block, task, budget if nlp.block.budgets else None)
            lbx, ubx = scheme.bounds(nlp.layout, lower, upper, task.start, task.goal, **moving)
            lbx, ubx = limit_bounds(nlp.layout, lbx, ubx, self.model, task)  # torque and speed limits, motors
            if x is None:
                x0 = self._guess(nlp, task, p, known)
            elif previous.layout == nlp.layout:
                x0 = x
            else:  # the previous phase ran another scheme: carry over the blocks both have
                x0 = self._guess(nlp, task, p, previous.layout.unpack(x))
            if iterate is not None and not static:
                x0 = np.asarray(iterate["x"], dtype=float)
                if x0.shape != (nlp.layout.n_variables,) or np.size(duals["lam_g0"]) != nlp.block.ng:
                    raise ValueError(f"iterate has {x0.size} variables and {np.size(duals['lam_g0'])} constraint "
                                     f"multipliers, the problem {nlp.layout.n_variables} and {nlp.block.ng}")
            setup = time.perf_counter() - t0
            if self.verbose:
                print(f"== {task.name}: {name.replace('_', '-')} stage, {nlp.layout.n_variables} variables, "
                      f"{nlp.block.ng} constraints ({'cached' if cached else f'built in {nlp.build_time:.1f} s'}) ==",
                      flush=True)
            if nlp.progress is not None:
                nlp.progress.start(f"{task.name}: {name.replace('_', '-')} phase on {task.N} intervals", lbx, ubx,
                                   lbg, ubg)
            t1 = time.perf_counter()
            sol = _run(solver, x0=x0, p=np.concatenate([p, extra]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **(duals or {}))
            wall_time = time.perf_counter() - t1
            stats = solver.stats()
            if nlp.progress is not None:
                nlp.progress.finish(stats["return_status"], int(stats["iter_count"]))
            x, previous = np.array(sol["x"]).ravel(), nlp
            if stats["return_status"] == "Invalid_Option":
                raise ValueError(f"Ipopt rejected an option of {self.ipopt} (see its message above)")
            if warm_start and len(kinds) == 2 and self.scheme_of(True) is self.scheme:
                duals = {"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
            phases.append(Phase(
                name=name, status=stats["return_status"], success=bool(stats["success"]),
                iterations=int(stats["iter_count"]), wall_time=wall_time, build_time=setup,
                timings={k: float(v) for k, v in stats.items() if k.startswith(("t_wall_", "n_call_"))},
            ))
            if not phases[-1].success:
                break  # a failed stage is reported, never used to warm-start the next
        result = _result(self.model, task, nlp, x, p, np.array(sol["g"]).ravel(), lbx, ubx, phases, options)
        if nlp.block.budgets:  # the budgets' totals, and whether they hold
            rows, notes = budgeting.report(budget, np.array(sol["g"]).ravel())
            result.validation["budgets"] = rows
            result.validation["notes"] += notes
            result.validation["ok"] = result.validation["ok"] and not notes
        result.phases[0].build_time += time.perf_counter() - t_start - sum(
            ph.wall_time + ph.build_time for ph in phases)  # the readout, counted once
        if fidelity:
            from ocp import fidelity as check

            result.validation["fidelity"] = check.check(result, self.model)
        result.iterate = {"x": x, "lam_x": np.array(sol["lam_x"]).ravel(), "lam_g": np.array(sol["lam_g"]).ravel()}
        return result

    def _from_coarse(self, coarse, *, pseudo_static, **values) -> Result:
        """``solve(coarse=...)``: the task on ``coarse`` uniform intervals, then this grid from it."""
        from ocp.refine import resampled

        if isinstance(coarse, bool) or not isinstance(coarse, (int, np.integer)) or not 0 < coarse < self.task.N:
            raise ValueError(f"coarse must be a number of intervals between 1 and N - 1 = {self.task.N - 1}, "
                             f"got {coarse!r}")
        rough = Problem(self.task.with_options(N=int(coarse), grid=None), model=self.model, transcription=self.scheme,
                        contacts=self.contacts, inactive=self.inactive, compiled=self.compiled,
                        parallel=self.parallel, ipopt=self.ipopt, verbose=self.verbose)
        first = rough.solve(pseudo_static=pseudo_static, fidelity=False,
                            **{k: v for k, v in values.items() if k not in ("fidelity", "refine", "max_intervals")})
        if not first.success:
            return first  # a failed coarse solve is the answer, never a start
        fine_task = self.with_values(*(values[k] for k in ("weights", "contact", "foot", "start", "goal", "T",
                                                            "q_lower", "q_upper")))
        guess = resampled(first, fine_task).blocks()
        taken = [name for name in guess if self.task.N <= COARSE_ABOVE or name in FROM_COARSE]
        result = self.solve(initial_guess={name: guess[name] for name in taken}, pseudo_static=False, task=fine_task,
                            fidelity=values["fidelity"], refine=values["refine"], max_intervals=values["max_intervals"])
        coarse_phases = [replace(ph, name=f"coarse_{ph.name}") for ph in first.phases]
        result.phases[:0] = coarse_phases
        result.options["coarse"] = int(coarse)
        result.options["from_coarse"] = taken  # the blocks the full dynamics started from
        return result

    def _guess(self, nlp: NLP, task: Task, p: np.ndarray, known: dict | None) -> np.ndarray:
        """Initial guess: the scheme's own (Section 4.1.4), with the blocks of ``known`` (a
        previous solution) that this layout has too; contact variables from the contact model
        along the guess unless known."""
        lay, scheme = nlp.layout, nlp.scheme
        nodes = {} if task.grid is None else {"nodes": task.nodes}
        guess = scheme.initial_guess(lay, task.start, task.goal, task.T, **nodes)
        for name, value in (known or {}).items():
            if name in lay.sizes:
                if np.shape(value) != lay.sizes[name]:
                    raise ValueError(f"initial guess: {name} has shape {np.shape(value)}, the problem "
                                     f"{lay.sizes[name]} (another N?)")
                guess[name] = np.asarray(value, dtype=float)
        if hasattr(scheme, "complete_guess"):  # blocks the scheme derives from the others
            guess = scheme.complete_guess(lay, guess, known or {}, p=p, t_nodes=task.T * task.nodes)
        missing = [b.name for b in lay.blocks if b.name not in guess]
        if missing:  # contact variables: a known solution's forces, or the contact model's along the guess
            shape = lay.sizes[missing[0]]
            known_forces = (known or {}).get("forces")
            if known_forces is not None and np.shape(known_forces)[0] == shape[0]:
                forces = np.asarray(known_forces)[:, list(nlp.form.points.force_points)]
            else:
                x = lay.pack({**guess, **{name: np.zeros(lay.sizes[name]) for name in missing}})
                stage = next(s for s in nlp.stages if "modelled" in s.outputs)
                forces = np.array(nlp.modelled(x[stage.index], p, stage.data)).T
            guess.update(nlp.form.contact.initial_guess(forces.reshape(shape)))
        return lay.pack(guess)


def _run(solver, **arguments):
    """Call Ipopt; a Ctrl-C stops it and is raised again (casadi would report it as a failure)."""
    interrupted = []
    main = threading.current_thread() is threading.main_thread()
    if main:
        def on_interrupt(signum, frame):
            interrupted.append(signum)
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGINT, on_interrupt)
    try:
        sol = solver(**arguments)
    except (KeyboardInterrupt, RuntimeError):
        if interrupted:
            raise KeyboardInterrupt("Ipopt was interrupted") from None
        raise
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt("Ipopt was interrupted")
    return sol


def _solver_options(verbose: bool, ipopt: dict | None) -> dict:
    opts = dict(IPOPT_DEFAULTS)
    opts["print_level"] = 5 if verbose else 0
    opts["sb"] = "yes"  # no banner
    opts.update(ipopt or {})
    return {"ipopt": opts, "print_time": False, "error_on_fail": False}


def _result(model, task: Task, nlp: NLP, x, p, g, lbx, ubx, phases, options) -> Result:
    form, lay, N = nlp.form, nlp.layout, task.N
    blocks = lay.unpack(x)
    out = nlp.readout(x, p)
    interval, node = out["interval"], out["node"]
    pts = form.points
    per_point = np.zeros((N, model.n_points, 2))
    forces = interval["forces"].reshape(N, pts.n_forces, 2)
    for j, k in enumerate(pts.force_points):
        per_point[:, k] = forces[:, j]
    points = np.array(model.points.map(N + 1)(blocks["q"].T)).reshape(2, model.n_points, N + 1, order="F")
    points = points.transpose(2, 0, 1)
    costs = {t.name: float(sum(o[f"cost:{t.name}"].sum() for o in (interval, node) if f"cost:{t.name}" in o))
             for t in task.costs}

    lbg, ubg = nlp.block.lbg, nlp.block.ubg
    equality = lbg == ubg
    max_defect = float(np.max(np.abs(g[equality] - lbg[equality]), initial=0.0))
    validation = {"max_defect": max_defect}
    notes = []
    for term in task.constraints:
        if term.report:
            values = (interval if term.needs_inputs else node).get(term.name, np.zeros((0,)))
            validation[term.report] = float(np.min(values)) if values.size else np.inf
    guard = node.get("guard", np.zeros((N + 1, 0)))[1:-1]
    validation["min_guard_height"] = float(np.min(guard)) if guard.size else np.inf
    inequality = ~equality
    worst = np.maximum(lbg[inequality] - g[inequality], g[inequality] - ubg[inequality])
    validation["max_inequality_violation"] = float(np.max(worst, initial=0.0))
    heights = points[:, 1, :] if task.ground else np.zeros_like(points[:, 1, :])
    validation["max_penetration"] = float(max(0.0, -np.min(heights[:, list(pts.active)], initial=0.0)))
    validation["max_inactive_penetration"] = float(max(0.0, -np.min(heights[:, list(pts.others)], initial=0.0)))
    # Ipopt relaxes bounds by bound_relax_factor (1e-8, relative) while it iterates.
    slack = 1e-7 * (1 + np.abs(lbx[np.isfinite(lbx)]).max(initial=0))
    validation["bounds_ok"] = bool(np.all(x >= lbx - slack) and np.all(x <= ubx + slack))
    if max_defect >= DEFECT_TOL:
        notes.append(f"equations violated by {max_defect:.2g}")
    if validation["max_inequality_violation"] >= MARGIN_TOL:
        notes.append(f"an inequality is violated by {validation['max_inequality_violation']:.2g}")
    if validation["max_inactive_penetration"] >= PENETRATION_TOL:
        notes.append(f"a point without an active contact is {1000 * validation['max_inactive_penetration']:.0f} mm "
                     "below the ground")
    if not validation["bounds_ok"]:
        notes.append("a variable is outside its bounds")
    validation["ok"] = not notes
    validation["notes"] = notes

    foot_values = next((interval[t.name] for t in task.constraints if t.report == "min_foot_margin"), np.zeros((N, 0)))
    grids = {b.name: b.grid for b in lay.blocks}
    grids.update({"forces": "intervals", "hinge": "intervals", "foot_margins": "intervals", "points": "nodes"})
    return Result(
        task=task.name, backend=model.backend, options=options, point_names=tuple(model.point_names),
        active=tuple(task.contacts), t=task.T * task.nodes, q=blocks["q"], v=blocks["v"], u=blocks["u"],
        forces=per_point, hinge=interval["reaction"], foot_margins=foot_values, points=points, costs=costs,
        phases=phases, validation=validation, definition=task,
        model={"name": model.name, "backend": model.backend, "nq": model.nq, "urdf": model.urdf},
        versions=versions(), grids={k: v for k, v in grids.items() if k in ("q", "v", "u", *Result.ARRAYS)},
    )
