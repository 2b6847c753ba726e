"""A parametric problem: built once, solved many times with new numbers.

``Problem(task, model, ...)`` fixes the structure (the model, the task's terms and contacts, N,
the transcription, the contact formulation, the policy for non-active points);
``solve(values, boundary, guess)`` takes new weights, contact and term parameters, horizon,
end postures and joint bounds (:mod:`ocp.inputs`) as the NLP's named parameters and bounds, and
rebuilds nothing. The built NLPs and their Ipopt solvers are cached in the process by structure
(the most recent :data:`CACHE_SIZE`), so a second Problem of the same structure is free too.
"""

from __future__ import annotations

import inspect
import itertools
import math
import signal
import threading
import time
from dataclasses import dataclass, field, fields, replace

import casadi as ca
import numpy as np
from cachetools import LRUCache

import robot
from ocp import budget as budgeting
from ocp import progress as progressing
from ocp.assembly import BlockNLP, Layout, Stage
from ocp.codegen import compile_functions
from ocp.contacts import formulation as contact_formulation
from ocp.formulation import Formulation, check_policy, check_task, joint_bounds, limit_bounds
from ocp.inputs import Boundary, Guess, Values
from ocp.result import CONSTRAINT, Phase, Result, versions
from ocp.tasks import Task
from ocp.transcriptions import scheme_key, scheme_options
from ocp.transcriptions import transcription as make_transcription

#: Ipopt settings used unless overridden: exact Hessian, MUMPS (the casadi wheel has no HSL).
IPOPT_DEFAULTS = {
    "linear_solver": "mumps",
    "max_iter": 3000,
    "tol": 1e-8,
    "mu_strategy": "monotone",  # measured: fewer and cheaper iterations than "adaptive" here
    # The fixed ends' bound multipliers cost casadi a second gradient per iteration; nothing needs them.
    "fixed_variable_treatment": "make_parameter_nodual",
    # MUMPS's own default workspace, 20 % above its estimate: Ipopt's 1000 % (allocated at every
    # factorisation) costs 13 to 15 % of an iteration from N = 400 up (benchmarks/speed.py --workspace);
    # Ipopt enlarges it and factorises again if MUMPS runs short.
    "mumps_mem_percent": 20,
}
LINEAR_SOLVERS = ("mumps", "spral")  # what the casadi wheel's Ipopt has
#: The NLP solvers: Ipopt (MUMPS on the whole KKT matrix) and FATROP (a Riccati recursion over the
#: stages of the NLP's stage-wise form, :mod:`ocp.fatrop`).
SOLVERS = ("ipopt", "fatrop")

#: Extra Ipopt settings for the dynamic stage when it starts from the pseudo-static primal and
#: dual solution (the thesis's future-work item of Chapter 6): keep the start, small barrier.
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}

#: Grids of more than this many intervals are long: a backend of LONG_GRID_REFUSED is refused on
#: them, and ``ocp.solve`` starts them from a coarse grid (:mod:`ocp.strategies.coarse`).
LONG_GRID = 1000
#: Backends refused on long grids, and why (benchmarks/long_grid.py).
LONG_GRID_REFUSED = {"lagrange": "at N = 2000 its full dynamics ran 500 iterations from the coarse start without "
                                 "converging (equations violated by 12), where the other two backends converge"}
DEFECT_TOL = 1e-6  # largest equality residual a valid solution may keep
MARGIN_TOL = 1e-6  # largest violation of an inequality a valid solution may keep
PENETRATION_TOL = 1e-3  # m: deepest a point without an active contact may go into the ground


@dataclass
class NLP:
    """One built NLP: its formulation, layout, pieces, assembled derivatives and solvers."""

    model: robot.Model  # kept alive with the NLP: the cache is keyed by its id
    form: Formulation
    scheme: object
    layout: Layout
    stages: list[Stage]
    block: BlockNLP
    readouts: dict[str, ca.Function]
    modelled: ca.Function  # the contact model's forces on every interval, for initial guesses
    build_time: float
    functions: dict = field(default_factory=dict)  # each stage's derivative Functions (compiled or not)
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

    def stagewise(self):
        """This NLP in FATROP's stage-wise form (:class:`ocp.fatrop.StagewiseNLP`), built once."""
        if "stagewise" not in self.solvers:
            from ocp.fatrop import StagewiseNLP

            self.solvers["stagewise"] = StagewiseNLP.of(self, self.functions)
        return self.solvers["stagewise"]

    def fatrop(self, options: dict, name: str, verbose: bool) -> ca.Function:
        key = ("fatrop", repr(sorted(options.items())), verbose)
        if key not in self.solvers:
            self.solvers[key] = self.stagewise().solver(name, options, verbose=verbose)
        return self.solvers[key]

    def solver(self, options: dict, name: str, keep: bool = True) -> ca.Function:
        """Ipopt on this NLP with ``options``, kept for the next solve with the same ones unless
        ``keep`` is False (a solve's own time limit: a new one each time, and building one takes ms)."""
        key = repr(sorted(options["ipopt"].items()))
        if key in self.solvers:
            return self.solvers[key]
        quiet = not options["ipopt"].get("print_level")  # Ipopt's own lines show the progress otherwise
        shown = {"iteration_callback": self.progress} if self.progress is not None and quiet else {}
        if self.block.implicit:  # an unsolved interval's NaN is a trial point Ipopt backs off from, not news
            shown["show_eval_warnings"] = False
        solver = ca.nlpsol(name, "ipopt", self.block.problem, {**options, **self.block.options, **shown})
        if keep:
            self.solvers[key] = solver
        return solver


#: The shortest time a phase is given (s) when a solve's time limit has run out before it starts:
#: the phase then ends after an iteration or so, reported as Maximum_WallTime_Exceeded.
MIN_WALL_TIME = 1e-3
CACHE_SIZE = 64  # built NLPs kept in the process (each holds its model, Functions and solvers)
_CACHE: LRUCache = LRUCache(maxsize=CACHE_SIZE)
_PROGRESS_NAMES = itertools.count()  # casadi Callbacks need distinct names


def clear_cache() -> None:
    """Forget every built NLP: the next Problem builds its own again (from the compiled
    derivatives on disk when their C is unchanged)."""
    _CACHE.clear()


def structure(task: Task) -> tuple:
    """What a Task fixes in the NLP's shape: a new value of anything else is a parameter."""
    return (task.N, task.grid, len(task.start), task.contacts, task.ground, tuple(t.structure() for t in task.terms))


def _build(model, task, scheme, contacts, inactive, pseudo_static, compiled, parallel, log, budget_rows=0) -> NLP:
    t0 = time.perf_counter()
    form = Formulation(model, task, contacts, inactive, pseudo_static, scheme.parameters)
    variables = form.contact.variables(form.points.n_forces)
    layout = scheme.layout(model.nq, task.N, variables)
    stages = scheme.stages(form, layout)
    functions = {stage.name: stage.functions() for stage in stages}
    if compiled:
        functions = compile_functions(functions, log=log, fingerprints={s.name: s.fingerprint() for s in stages})
    block = BlockNLP(layout.n_variables, form.spec.size, stages, functions, parallel=parallel, budget_rows=budget_rows,
                     weights=budgeting.weight_indices(form) if budget_rows else ())
    readouts = {stage.name: stage.readout() for stage in stages}
    modelled = next(stage.readout(["modelled"]) for stage in stages if "modelled" in stage.outputs)
    progress = (progressing.Progress(f"progress_{next(_PROGRESS_NAMES)}", layout.n_variables, block.ng)
                if layout.n_variables > progressing.VARIABLES else None)
    return NLP(model, form, scheme, layout, stages, block, readouts, modelled, time.perf_counter() - t0,
               functions=functions, progress=progress)


def check_fatrop(options: dict) -> dict:
    for key, value in options.items():
        if not isinstance(key, str) or not isinstance(value, (bool, int, float)) or not np.isfinite(value):
            raise ValueError(f"FATROP option {key!r} must be a finite number or a boolean, got {value!r}")
    margin = options.get("convexify_margin", 1.0)
    if isinstance(margin, bool) or not margin > 0:
        raise ValueError(f"FATROP's convexify_margin must be positive (the smallest eigenvalue a stage's Hessian "
                         f"block keeps), got {options['convexify_margin']!r}")
    return dict(options)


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
    """A task's NLP on a model, built once per structure and solved with new values.

    Parameters
    ----------
    task
        A :class:`~ocp.tasks.Task`: its structure (terms, contacts, N) and default values.
    model
        The :class:`robot.Model` it moves (``robot.humanoid(backend)``, ``robot.load_urdf(...)``).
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
    compiled
        Generate C for the per-piece derivatives and compile it once (cached on disk);
        otherwise evaluate them in casadi's virtual machine.
    parallel
        Threads evaluating the pieces (casadi's map with "thread"): a number for every piece
        (1: serial), or None (default) for every core on the pieces of an implicit integrator
        (multiple shooting's Radau IIA intervals) and serial calls of the others
        (:class:`ocp.assembly.BlockNLP`).
    ipopt
        Extra Ipopt options.
    solver
        ``"ipopt"`` or ``"fatrop"`` (:data:`SOLVERS`): FATROP solves the NLP's stage-wise form
        (:mod:`ocp.fatrop`; a scheme of interval and node stages, no budget rows) and returns its
        multipliers, but takes no initial ones (a warm start is primal only).
    fatrop
        Extra FATROP options (:data:`ocp.fatrop.FATROP_DEFAULTS` are its defaults here), and
        ``max_wall_time`` (s) and ``convexify_margin`` (each stage's Hessian block made positive
        definite, its eigenvalues clipped at this: :class:`ocp.fatrop.StageConvexified`).
    verbose
        Print the solver's iteration log.
    budget_rows
        Rows bounding totals of cost terms over the horizon (:mod:`ocp.budget`), built into the
        dynamic phase; each solve then gives that many ``Values(budgets=[Budget(...), ...])``.
    """

    def __init__(self, task: Task, model: robot.Model, transcription="midpoint", contacts: str = "augmented",
                 inactive: str = "minimal", compiled: bool = True, parallel: int | None = None, ipopt: dict | None = None,
                 verbose: bool = False, budget_rows: int = 0, solver: str = "ipopt", fatrop: dict | None = None):
        if not isinstance(task, Task):
            raise ValueError(f"task must be an ocp.Task, got {type(task).__name__} (a built-in task's name: "
                             "ocp.humanoid_task(name), a task file: ocp.task_file.load(path))")
        if not isinstance(model, robot.Model):
            raise ValueError(f"model must be a robot.Model (robot.humanoid(), robot.load_urdf(...)), "
                             f"got {type(model).__name__}")
        if model.backend in LONG_GRID_REFUSED and task.N > LONG_GRID:
            raise ValueError(f"the {model.backend} backend takes at most {LONG_GRID} intervals, not {task.N}: "
                             f"{LONG_GRID_REFUSED[model.backend]}; use backend='pinocchio' (the default) or "
                             "'closed_form'")
        self.model, self.task = model, task
        self.scheme = make_transcription(transcription)
        if hasattr(self.scheme, "for_task"):  # options the scheme settles from the task (sub-steps)
            self.scheme = self.scheme.for_task(task)
        contact_formulation(contacts)  # names an unknown one before anything is built
        check_policy(inactive)
        check_task(self.model, task)
        if parallel is not None and (isinstance(parallel, bool) or not isinstance(parallel, (int, np.integer))
                                     or parallel < 1):
            raise ValueError(f"parallel must be a number of threads (1 or more) or None, got {parallel!r}")
        self.contacts, self.inactive, self.compiled = contacts, inactive, compiled
        self.parallel = None if parallel is None else int(parallel)
        self.ipopt = check_ipopt(ipopt or {})
        self.budget_rows = budgeting.check_count(budget_rows)
        self.verbose = verbose
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        if solver == "fatrop" and self.budget_rows:
            raise ValueError("FATROP takes no budget rows (they sum over every stage): use solver='ipopt'")
        self.solver, self.fatrop = solver, check_fatrop(fatrop or {})

    def for_task(self, task: Task, transcription=None, ipopt: dict | None = None) -> "Problem":
        """A Problem of the same kind (model, scheme, formulation, settings) on another task, e.g.
        another grid (the coarse start, mesh refinement), or with another ``transcription``, or
        with more ``ipopt`` options."""
        scheme = self.scheme if transcription is None else transcription
        return Problem(task, self.model, transcription=scheme, contacts=self.contacts, inactive=self.inactive,
                       compiled=self.compiled, parallel=self.parallel, ipopt={**self.ipopt, **(ipopt or {})},
                       verbose=self.verbose,
                       budget_rows=self.budget_rows, solver=self.solver, fatrop=self.fatrop)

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
        # id(model) stays unique while its NLP is cached: the NLP holds the model
        return (id(self.model), structure(self.task), scheme_key(self.scheme_of(pseudo_static)), self.contacts,
                self.inactive, pseudo_static, self.compiled, self.parallel, 0 if pseudo_static else self.budget_rows)

    def is_built(self, pseudo_static: bool) -> bool:
        """Whether the phase's NLP is in the process-wide cache (its next solve builds nothing)."""
        return self._key(pseudo_static) in _CACHE

    def nlp(self, pseudo_static: bool) -> NLP:
        """The built NLP of one phase, from the process-wide cache when its structure was built."""
        key = self._key(pseudo_static)
        if key not in _CACHE:
            _CACHE[key] = _build(self.model, self.task, self.scheme_of(pseudo_static), self.contacts, self.inactive,
                                 pseudo_static, self.compiled, self.parallel, log=print if self.verbose else None,
                                 budget_rows=0 if pseudo_static else self.budget_rows)
        return _CACHE[key]

    def task_with(self, values: Values | None = None, boundary: Boundary | None = None) -> Task:
        """The task with the new values and boundary; its structure must stay the one built."""
        values, boundary = _checked(values, Values), _checked(boundary, Boundary)
        task = self.task
        if values.weights is not None:
            task = task.with_weights(values.weights)
        for name, changes in (values.terms or {}).items():
            term = task.term(name)  # names an unknown term
            unknown = sorted(set(changes) - {f.name for f in fields(term)} | ({"name"} & set(changes)))
            if unknown:
                raise ValueError(f"Values.terms: term {name!r} ({type(term).__name__}) has no parameter {unknown}")
            new = replace(term, **changes)
            kind = "costs" if term in task.costs else "constraints"
            task = replace(task, **{kind: tuple(new if t is term else t for t in getattr(task, kind))})
        changes = {k: v for k, v in (("contact", values.contact), ("T", values.T), ("start", boundary.start),
                                     ("goal", boundary.goal), ("q_lower", boundary.q_lower),
                                     ("q_upper", boundary.q_upper)) if v is not None}
        task = replace(task, **changes) if changes else task
        if structure(task) != structure(self.task):
            raise ValueError(f"the new values change the structure of task {task.name!r} (a term's shape or a "
                             "structural field): build a new Problem for it")
        return task

    def numbers(self, values: Values | None = None, boundary: Boundary | None = None,
                pseudo_static: bool = False) -> dict[str, np.ndarray]:
        """What a solve hands the phase's NLP, without solving: its parameters ``p`` (budgets'
        entries last) and bounds ``lbx``, ``ubx``, ``lbg``, ``ubg`` (the real-time iteration's
        QP is built from them)."""
        values, boundary = _checked(values, Values), _checked(boundary, Boundary)
        task = self.task_with(values, boundary)
        return self._numbers(self.nlp(pseudo_static), task, values, boundary)

    @staticmethod
    def _parameters(nlp: NLP, task: Task, values: Values) -> np.ndarray:
        """The NLP's own parameters (the budgets' entries aside)."""
        own = nlp.scheme.parameter_values(task)
        if values.clock is not None:
            if "clock" not in own:
                raise ValueError(f"Values.clock needs a scheme built with clock=True, not {nlp.scheme.name} without it")
            own["clock"] = values.clock
        return nlp.form.spec.pack(nlp.form.parameter_values(task, own))

    def _numbers(self, nlp: NLP, task: Task, values: Values, boundary: Boundary) -> dict[str, np.ndarray]:
        scheme = nlp.scheme
        p = self._parameters(nlp, task, values)
        extra, lbg, ubg = budgeting.values(nlp.block, task, values.budgets if nlp.block.budget_rows else None)
        lower, upper = joint_bounds(self.model, task)
        lbx, ubx = scheme.bounds(nlp.layout, lower, upper, task.start, task.goal, **boundary.moving)
        lbx, ubx = limit_bounds(nlp.layout, lbx, ubx, self.model, task)  # torque and speed limits, motors
        return {"p": np.concatenate([p, extra]), "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}

    def initial_point(self, values: Values | None = None, boundary: Boundary | None = None,
                      guess: Guess | None = None, pseudo_static: bool = False) -> np.ndarray:
        """The phase's starting point x0 as a solve makes it: the scheme's own guess (Section
        4.1.4) with the blocks of ``guess`` that the layout has; contact variables from the
        contact model along it."""
        values, boundary, guess = _checked(values, Values), _checked(boundary, Boundary), _checked(guess, Guess)
        task = self.task_with(values, boundary)
        nlp = self.nlp(pseudo_static)
        return self._guess(nlp, task, self._parameters(nlp, task, values), guess.blocks)

    def solve(self, values: Values | None = None, boundary: Boundary | None = None, guess: Guess | None = None,
              pseudo_static: bool = True, warm_start: bool = False, time_limit: float | None = None) -> Result:
        """Solve with new values and boundary from ``guess`` and return a :class:`Result`.

        Parameters
        ----------
        values, boundary, guess
            :class:`~ocp.inputs.Values`, :class:`~ocp.inputs.Boundary`, :class:`~ocp.inputs.Guess`;
            None: the task's values and ends, the scheme's guess.
        pseudo_static
            Solve without inertia first (PS), then the full dynamics from there (D); False: D only.
        warm_start
            Start the dynamic phase from the pseudo-static phase's multipliers too, with the
            :data:`WARM_START` settings (the thesis's future-work item of Chapter 6).
        time_limit
            Seconds for the whole solve, every phase: each phase may use what the ones before left
            (Ipopt's ``max_wall_time``, FATROP's guard, whichever is shorter with the Problem's own),
            and one that runs out ends the solve as ``Maximum_WallTime_Exceeded``. None: no limit.

        Strategies that solve several times (a coarse grid first, mesh refinement) and the
        fidelity check after a solve are in :mod:`ocp.strategies` and :mod:`ocp.fidelity`;
        ``ocp.solve`` runs them in one call. Every Result has ``result.iterate``, the last
        phase's primal-dual point (in memory only), for ``Guess(iterate=...)``.
        """
        values, boundary, guess = _checked(values, Values), _checked(boundary, Boundary), _checked(guess, Guess)
        t_start = time.perf_counter()
        if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(time_limit, (int, float))
                                       or not time_limit > 0 or not math.isfinite(time_limit)):
            raise ValueError(f"time_limit must be a positive number of seconds or None, got {time_limit!r}")
        deadline = None if time_limit is None else t_start + float(time_limit)
        task = self.task_with(values, boundary)
        check_task(self.model, task)
        if hasattr(self.scheme, "check"):
            self.scheme.check(task)
        if warm_start and self.solver == "fatrop":
            raise ValueError("warm_start starts the dynamic phase from multipliers, which FATROP does not take: "
                             "use solver='ipopt'")
        moving = boundary.moving
        if moving and "start_velocity" not in inspect.signature(self.scheme.bounds).parameters:
            raise ValueError(f"the {self.scheme.name} transcription does not take {', '.join(moving)}")
        known = guess.blocks
        if known is not None and np.shape(known["q"])[0] != task.N + 1:
            raise ValueError(f"Guess.blocks has {np.shape(known['q'])[0] - 1} intervals, the problem {task.N}")
        options = {"transcription": self.scheme.name, "transcription_options": scheme_options(self.scheme),
                   "contacts": self.contacts, "inactive": self.inactive,
                   "pseudo_static": pseudo_static, "warm_start": warm_start, "N": task.N, "T": task.T,
                   "solver": self.solver, "compiled": self.compiled}
        if self.solver == "ipopt":
            options["ipopt"] = {**IPOPT_DEFAULTS, **self.ipopt}
        else:
            from ocp.fatrop import FATROP_DEFAULTS

            options["fatrop"] = {**FATROP_DEFAULTS, **self.fatrop}
        options.update({k: np.asarray(v).tolist() for k, v in moving.items()})  # a re-plan says where it started

        phases, x, duals, nlp, sol, previous = [], None, None, None, None, None
        kinds = [("pseudo_static", True), ("dynamic", False)] if pseudo_static else [("dynamic", False)]
        for name, static in kinds:
            t0 = time.perf_counter()
            cached = self.is_built(static)
            nlp = self.nlp(static)
            if guess.iterate is not None and not static:  # a previous solve's primal-dual point (ocp.mpc)
                duals = {"lam_x0": guess.iterate["lam_x"], "lam_g0": guess.iterate["lam_g"]}
            numbers = self._numbers(nlp, task, values, boundary)
            p, lbx, ubx, lbg, ubg = (numbers[k] for k in ("p", "lbx", "ubx", "lbg", "ubg"))
            if guess.iterate is not None and not static:
                x0 = np.asarray(guess.iterate["x"], dtype=float)
                if x0.shape != (nlp.layout.n_variables,) or np.size(duals["lam_g0"]) != nlp.block.ng:
                    raise ValueError(f"Guess.iterate has {x0.size} variables and {np.size(duals['lam_g0'])} "
                                     f"constraint multipliers, the problem {nlp.layout.n_variables} and {nlp.block.ng}")
            elif x is None:
                x0 = self._guess(nlp, task, p, known)
            elif previous.layout == nlp.layout:
                x0 = x
            else:  # the previous phase ran another scheme: carry over the blocks both have
                x0 = self._guess(nlp, task, p, previous.layout.unpack(x))
            setup = time.perf_counter() - t0
            if self.verbose:
                print(f"== {task.name}: {name.replace('_', '-')} stage, {nlp.layout.n_variables} variables, "
                      f"{nlp.block.ng} constraints ({'cached' if cached else f'built in {nlp.build_time:.1f} s'}) ==",
                      flush=True)
            if nlp.progress is not None:
                nlp.progress.start(f"{task.name}: {name.replace('_', '-')} phase on {task.N} intervals", lbx, ubx,
                                   lbg, ubg)
            t1 = time.perf_counter()
            left = None if deadline is None else max(deadline - time.perf_counter(), MIN_WALL_TIME)
            sol, stats = self._run_solver(nlp, f"{task.name}_{name}", duals, left, x0=x0, p=p, lbx=lbx, ubx=ubx,
                                          lbg=lbg, ubg=ubg)
            wall_time = time.perf_counter() - t1
            if nlp.progress is not None:
                nlp.progress.finish(stats["return_status"], int(stats["iter_count"]))
            x, previous = sol["x"], nlp
            if warm_start and len(kinds) == 2 and self.scheme_of(True) is self.scheme:
                duals = {"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
            phases.append(Phase(
                name=name, status=stats["return_status"], success=bool(stats["success"]),
                iterations=int(stats["iter_count"]), wall_time=wall_time, build_time=setup,
                timings={k: float(v) for k, v in stats.items() if k.startswith(("t_wall_", "n_call_"))},
            ))
            if not phases[-1].success:
                break  # a failed stage is reported, never used to warm-start the next
        g = sol["g"]
        result = _result(self.model, task, nlp, x, p[:nlp.form.spec.size], g, lbx, ubx, phases, options)
        if nlp.block.budget_rows:  # the budgets' totals, and whether they hold
            rows, notes = budgeting.report(values.budgets, g)
            result.validation["budgets"] = rows
            result.validation["notes"] += notes
            result.validation["ok"] = result.validation["ok"] and not notes
        result.phases[0].build_time += time.perf_counter() - t_start - sum(
            ph.wall_time + ph.build_time for ph in phases)  # the readout, counted once
        result.iterate = {"x": x, "lam_x": sol["lam_x"], "lam_g": sol["lam_g"]}
        return result

    def _run_solver(self, nlp: NLP, name: str, duals: dict | None, left: float | None,
                    **arguments) -> tuple[dict, dict]:
        """One phase's solve by the Problem's solver, within ``left`` s (None: the Problem's own
        limit): its solution in the block NLP's variables and rows ({"x", "lam_x", "lam_g", "g"} as
        arrays) and its statistics, with "return_status" in Ipopt's words for either solver."""
        own = self.ipopt if self.solver == "ipopt" else self.fatrop
        limit = own.get("max_wall_time") if left is None else min(left, own.get("max_wall_time", math.inf))
        if self.solver == "ipopt":
            ipopt = {**WARM_START, **self.ipopt} if duals is not None else dict(self.ipopt)
            if left is not None:
                ipopt["max_wall_time"] = limit
            solver = nlp.solver(_solver_options(self.verbose, ipopt), name, keep=left is None)
            sol = _run(solver, **arguments, **(duals or {}))
            stats = solver.stats()
            if stats["return_status"] == "Invalid_Option":
                raise ValueError(f"Ipopt rejected an option of {self.ipopt} (see its message above)")
            return {k: np.array(sol[k]).ravel() for k in ("x", "lam_x", "lam_g", "g")}, stats
        from ocp.fatrop import status  # FATROP takes no initial multipliers: ``duals`` go unused

        form = nlp.stagewise()
        solver = nlp.fatrop(self.fatrop, name, self.verbose)
        form.guard.arm(limit)
        sol = _run(solver, stop=form.guard.interrupt, x0=form.variables(arguments["x0"]), p=arguments["p"],
                   **form.bounds(*(arguments[k] for k in ("lbx", "ubx", "lbg", "ubg"))))
        stats = dict(solver.stats())
        stats["return_status"] = "Maximum_WallTime_Exceeded" if form.guard.stopped else status(
            int(stats["fatrop"]["return_flag"]))
        # as casadi's Ipopt: an acceptable point is a success too
        stats["success"] = stats["return_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        y, lam_y = np.array(sol["x"]).ravel(), np.array(sol["lam_x"]).ravel()
        return {"x": y[form.y_of_x], "lam_x": lam_y[form.y_of_x], "lam_g": form.block_rows(sol["lam_g"]),
                "g": form.block_rows(sol["g"])}, stats

    def _guess(self, nlp: NLP, task: Task, p: np.ndarray, known: dict | None) -> np.ndarray:
        lay, scheme = nlp.layout, nlp.scheme
        p = p[:nlp.form.spec.size]  # not budgets'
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


def _checked(value, kind):
    """``value`` if it is a ``kind`` (an empty one for None), else an error naming both."""
    if value is None:
        return kind()
    if not isinstance(value, kind):
        raise ValueError(f"expected an ocp.{kind.__name__} (or None), got {type(value).__name__}")
    return value


def _run(solver, stop=None, **arguments):
    """Call the solver; a Ctrl-C stops it and is raised again (casadi would report it as a failure).
    ``stop`` is called first, for a solver that never returns to Python by itself (FATROP's guard)."""
    interrupted = []
    main = threading.current_thread() is threading.main_thread()
    if main:
        def on_interrupt(signum, frame):
            interrupted.append(signum)
            if stop is not None:
                stop()
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGINT, on_interrupt)
    try:
        sol = solver(**arguments)
    except (KeyboardInterrupt, RuntimeError):
        if interrupted:
            raise KeyboardInterrupt("the solver was interrupted") from None
        raise
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt("the solver was interrupted")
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

    # what each reporting constraint term's rows are, on its stage's grid (the humanoid's foot margins)
    constraints = {t.name: (interval if t.needs_inputs else node)[t.name] for t in task.constraints
                   if t.report and t.name in (interval if t.needs_inputs else node)}
    grids = {b.name: b.grid for b in lay.blocks}
    grids.update({"forces": "intervals", "base_reaction": "intervals", "points": "nodes"})
    grids.update({CONSTRAINT + t.name: "intervals" if t.needs_inputs else "nodes" for t in task.constraints
                  if t.name in constraints})
    return Result(
        task=task.name, backend=model.backend, options=options, point_names=tuple(model.point_names),
        active=tuple(task.contacts), t=task.T * task.nodes, q=blocks["q"], v=blocks["v"], u=blocks["u"],
        forces=per_point, base_reaction=interval["base_reaction"], points=points, costs=costs, constraints=constraints,
        phases=phases, validation=validation, definition=task,
        model={"name": model.name, "backend": model.backend, "nq": model.nq, "urdf": model.urdf},
        versions=versions(),
        grids={k: v for k, v in grids.items() if k in ("q", "v", "u", *Result.ARRAYS) or k.startswith(CONSTRAINT)},
    )
