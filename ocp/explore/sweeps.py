"""Sweeps (``ocp.sweep``): many solves of one task over a grid of settings, on Dask distributed.

``sweep(task, grid={"kappa": [3e4, 5e4], "L_yH": [100, 1000]}, out="sweeps/k")`` solves every
combination, each run on a Dask worker: a :class:`distributed.LocalCluster` with one
single-threaded worker per core by default, or the scheduler at ``scheduler=ADDRESS`` (the same
code path). Each worker keeps one :class:`ocp.Problem` per structure (task terms, N, backend,
transcription, contact formulation, budgets) and re-solves it with each run's parameters; what
crosses the network is the run's settings one way and its Result the other.

The client writes, as runs complete:

- ``DIR/runs/<id>/result.npz, result.json``: each run's Result (failed solves too);
- ``DIR/runs/<id>/row.json``: its row, written after its Result, so a row on disk means the run
  is finished (a run that raised is a row with ``status = "error: ..."`` and no Result);
- ``DIR/runs.parquet``: every finished row (the run table, typed columns: :func:`read_table`),
  rewritten atomically after each one; :func:`export_csv` writes it as ``DIR/runs.csv``;
- ``DIR/sweep.json``: the task and the planned runs, so that ``resume=True`` checks it continues
  the same sweep and skips every run that has a row.

A run's id is a hash of its settings: a resumed sweep repeats nothing that finished, and a
killed one loses only the runs that were being solved.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import itertools
import json
import logging
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from cachetools import LRUCache
from filelock import FileLock, Timeout

import robot
from ocp.contacts import FORMULATIONS
from ocp.formulation import INACTIVE_POLICIES
from ocp.storage import OutputError, dumps_json, plain, write_atomic, write_json
from ocp.transcriptions import TRANSCRIPTIONS
from robot.contact import ContactModel
from robot.foot import Foot

CONTACT = ContactModel.names()  # F0, kappa, mu, xdot_ref
FOOT = tuple(f"foot.{name}" for name in Foot.names())  # the humanoid's feet: a01, a02, mu
WEIGHTS = ("L_u", "L_qd", "L_qdd", "L_yH")  # the cost terms' names (L_u: a factor on the task's W_u)
CHOICES = {"backend": robot.BACKENDS, "transcription": tuple(TRANSCRIPTIONS), "contacts": tuple(FORMULATIONS),
           "inactive": INACTIVE_POLICIES, "mode": ("PS+D", "D")}
NUMBERS = ("T",) + CONTACT + FOOT + WEIGHTS
INTEGERS = ("N", "max_iter")
#: Every name a grid may sweep, with what it is.
GRID_NAMES = {
    **{k: "contact parameter of robot.contact.ContactModel (SI units)" for k in CONTACT},
    **{k: "foot parameter of robot.foot.Foot (m, -)" for k in FOOT},
    "L_u": "factor on the task's torque weights W_u", "L_qd": "weight of L_qd", "L_qdd": "weight of L_qdd",
    "L_yH": "weight of L_yH", "T": "horizon, s", "N": "collocation intervals", "max_iter": "Ipopt's iteration limit",
    **{k: "one of " + ", ".join(v) for k, v in CHOICES.items()},
}
#: Settings a run may have besides the grid's names (set by ocp.explore.pareto and ocp.explore.multistart).
EXTRA = ("weights", "budgets", "guess", "perturb")
DEFAULTS = {"backend": robot.DEFAULT_BACKEND, "transcription": "midpoint", "contacts": "augmented", "inactive": "minimal",
            "mode": "PS+D"}


# -- settings ------------------------------------------------------------------------------------

def parse_grid(items) -> dict[str, list]:
    """``["kappa=3e4,5e4", "backend=pinocchio"]`` -> {"kappa": [30000.0, 50000.0], ...}; errors name
    the bad item."""
    grid = {}
    for item in items:
        name, sep, values = str(item).partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise ValueError(f"--grid {item!r}: expected NAME=V1,V2,...")
        if name in grid:
            raise ValueError(f"--grid names {name!r} twice")
        grid[name] = [v.strip() for v in values.split(",")]
    return check_grid(grid)


def check_grid(grid: dict) -> dict[str, list]:
    """The grid with every value converted and checked: numbers for numbers, known choices."""
    if not isinstance(grid, dict):
        raise ValueError(f"grid must be a mapping {{name: values}}, got {type(grid).__name__}")
    out = {}
    for name, values in grid.items():
        values = list(values) if isinstance(values, (list, tuple, np.ndarray)) else [values]
        if not values:
            raise ValueError(f"grid {name!r} has no values")
        out[name] = [check_value(name, v) for v in values]
        if len(set(map(repr, out[name]))) != len(out[name]):
            raise ValueError(f"grid {name!r} repeats a value: {out[name]}")
    return out


def check_value(name: str, value):
    """One grid value, converted; an unknown name or a bad value raises a ValueError naming it."""
    if name not in GRID_NAMES:
        raise ValueError(f"unknown grid name {name!r}; the names are {', '.join(GRID_NAMES)}")
    if name in CHOICES:
        if value not in CHOICES[name]:
            raise ValueError(f"grid {name}={value!r}: choose one of {', '.join(CHOICES[name])}")
        return value
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"grid {name}={value!r}: not a number") from None
    if name in INTEGERS:
        if not number.is_integer() or number < 1:
            raise ValueError(f"grid {name}={value!r}: must be a positive integer")
        return int(number)
    if not math.isfinite(number) or number < 0 or (number == 0 and name not in WEIGHTS):
        raise ValueError(f"grid {name}={value!r}: must be a finite {'non-negative' if name in WEIGHTS else 'positive'} "
                         "number")
    return number


def combinations(grid: dict) -> list[dict]:
    """Every combination of the grid's values, the last name varying fastest."""
    names = list(grid)
    return [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]


def run_id(task_key: str, settings: dict) -> str:
    """A stable id of a run: its task and settings, hashed."""
    text = json.dumps({"task": task_key, **settings}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def _task_key(task) -> str:
    return task if isinstance(task, str) else json.dumps(task.to_dict(), sort_keys=True, default=str)


# -- what a worker does --------------------------------------------------------------------------

# Per worker process, the most recent: one Problem per structure, re-solved run after run, and the
# benchmark tasks by (name, contact, foot), whose postures are searched once.
_PROBLEMS: LRUCache = LRUCache(maxsize=16)
_TASKS: LRUCache = LRUCache(maxsize=64)


def _task(task, settings: dict):
    """The run's Task: a benchmark's postures are searched again with the run's contact and feet
    (as :func:`ocp.humanoid.studies.contact_sweep` does); a given Task keeps its own."""
    from ocp.humanoid import humanoid_task, with_foot

    contact_changes = {k: settings[k] for k in CONTACT if k in settings}
    foot_changes = {k[5:]: settings[k] for k in FOOT if k in settings}
    if isinstance(task, str):
        key = (task, replace(ContactModel(), **contact_changes), replace(Foot(), **foot_changes))
        if key not in _TASKS:
            _TASKS[key] = humanoid_task(task, contact=key[1], foot=key[2])
        solved = _TASKS[key]
    else:
        solved = replace(task, contact=replace(task.contact, **contact_changes))
        if foot_changes:
            solved = with_foot(solved, **foot_changes)
    return solved.with_options(N=settings["N"]) if "N" in settings else solved


def _weights(task, settings: dict) -> dict:
    weights = {k: (tuple(v) if isinstance(v, list) else v) for k, v in (settings.get("weights") or {}).items()}
    for name in WEIGHTS:
        if name in settings:
            own = task.weights.get(name, weights.get(name))
            if own is None:
                raise ValueError(f"task {task.name!r} has no cost term {name}")
            weights[name] = tuple(settings[name] * x for x in own) if name == "L_u" else settings[name]
    return weights


def perturbed_guess(task, model, seed, scale: float) -> dict:
    """A seeded initial guess: the straight line from start to goal plus smooth random bends.

    q(s) = start + s (goal - start) + sum_m a_m sin(m pi s) / m, m = 1, 2, 3, with a_m ~ N(0,
    scale^2) rad per joint (``seed``: an integer or a sequence of them, for numpy's default_rng),
    clipped to the joint bounds; v its time derivative (zero at the ends).
    Returns the blocks {"q": (N+1, nq), "v": (N+1, nq)} for ``Problem.solve(guess=Guess(blocks))``.
    """
    from ocp.formulation import joint_bounds

    rng = np.random.default_rng(seed)
    s = task.nodes[:, None]
    start, goal = np.asarray(task.start), np.asarray(task.goal)
    bends = sum(rng.normal(0.0, scale, start.size) * np.sin(m * np.pi * s) / m for m in (1, 2, 3))
    lower, upper = joint_bounds(model, task)
    q = np.clip(start + s * (goal - start) + bends, lower, upper)
    v = np.gradient(q, task.T * task.nodes, axis=0)
    v[0] = v[-1] = 0.0
    return {"q": q, "v": v}


def execute(task, settings: dict, guess=None, model=None) -> tuple[dict, object]:
    """Solve one run on this process (a Dask worker) on ``model`` (None: the humanoid of the
    run's backend); returns (its row, its Result or None).

    An exception becomes a failed row naming it: one bad run never stops a sweep.
    """
    from ocp import fidelity
    from ocp.budget import Budget
    from ocp.inputs import Guess, of_task
    from ocp.problem import Problem, structure

    t0 = time.perf_counter()
    row = {"worker": _worker_name()}
    try:
        s = {**DEFAULTS, **settings}
        solved = _task(task, s)
        budgets = [Budget(b["weights"], float(b["limit"]) if b.get("limit") is not None else math.inf)
                   for b in s.get("budgets") or ()]
        robot_model = model if model is not None else robot.humanoid(s["backend"])
        # one scattered model per worker: its id keys the NLP cache, run after run
        key = (id(robot_model), structure(solved), s["transcription"], s["contacts"], s["inactive"], len(budgets),
               s.get("max_iter"))
        if key not in _PROBLEMS:
            ipopt = {"max_iter": int(s["max_iter"])} if s.get("max_iter") else None
            _PROBLEMS[key] = Problem(solved, robot_model, transcription=s["transcription"], contacts=s["contacts"],
                                     inactive=s["inactive"], ipopt=ipopt, budget_rows=len(budgets),
                                     parallel=1)  # a worker per core already
        problem = _PROBLEMS[key]
        if s.get("perturb"):
            guess = perturbed_guess(solved, problem.model, s["perturb"]["seed"], float(s["perturb"]["scale"]))
        values, boundary = of_task(solved.with_options(weights=_weights(solved, s), **({"T": s["T"]} if "T" in s
                                                                                      else {})))
        values = replace(values, budgets=budgets or None)
        result = problem.solve(values, boundary, Guess(blocks=guess), pseudo_static=s["mode"] == "PS+D")
        result.validation["fidelity"] = fidelity.check(result, problem.model)
    except Exception as err:  # noqa: BLE001 (any failure of a run is its row, never the sweep's end)
        row.update(success=False, status=f"error: {type(err).__name__}: {err}", time=time.perf_counter() - t0)
        return row, None
    row.update(describe(result))
    row["time"] = time.perf_counter() - t0
    return row, result


def describe(result) -> dict:
    """A Result's row: success, status, iterations, times, costs, budgets, validation, fidelity."""
    v = result.validation
    row = {"success": result.success, "status": result.status, "failure": result.failure,
           "iterations": result.iterations, "phases": "+".join(str(p.iterations) for p in result.phases),
           "solve_time": result.solve_time, "cost": result.total_cost}
    row.update({f"cost.{k}": float(c) for k, c in result.costs.items()})
    for j, b in enumerate(v.get("budgets") or ()):
        row[f"budget.{j}"] = b["value"]
    reports = [t.report for t in result.definition.constraints if t.report] if result.definition else []
    for k in ("max_defect", *reports, "max_penetration", "max_inactive_penetration",
              "max_inequality_violation", "ok"):
        if k in v:
            row[k] = v[k]
    fidelity = v.get("fidelity") or {}
    for k in ("max_angle_error", "p90_angle_error"):
        if k in fidelity:
            row[f"fidelity.{k}"] = fidelity[k]
    return row


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


# -- the client ----------------------------------------------------------------------------------

@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, timeout: float = 10.0):
    """A Dask client: to the scheduler at ``scheduler``, or to a new LocalCluster with ``workers``
    single-threaded worker processes (default: one per core). Errors name an unreachable
    scheduler and one without workers."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise ImportError(f"sweeps run on Dask distributed, which is not installed ({err}); "
                          "pip install 'dask[distributed]'") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError) as err:
            raise ValueError(f"cannot reach the Dask scheduler at {scheduler!r}: {err}") from None
        local = None
    else:
        n = workers or os.cpu_count() or 1
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                             silence_logs=logging.CRITICAL)
        client = Client(local)
    try:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=timeout)
            except TimeoutError:
                raise ValueError(f"the Dask scheduler at {scheduler!r} has no workers (waited {timeout:g} s)") from None
        yield client
    finally:
        client.close()
        if local is not None:
            local.close()


def progress_bar(ids: list[str], rows: dict, enabled: bool = True, file=None):
    """A tqdm bar on stderr over a sweep's runs ``ids``, starting from those finished in ``rows``
    (by id): runs done of all, ok and failed counts, elapsed time and the time left."""
    from tqdm import tqdm  # here: tqdm's import costs the CLI's start 15 ms, and only a sweep shows one

    return tqdm(total=len(ids), initial=sum(i in rows for i in ids), unit="run", desc="sweep",
                postfix=_tally(ids, rows), file=file if file is not None else sys.stderr, disable=not enabled)


def advance(bar, ids: list[str], rows: dict) -> None:
    """One more run of ``ids`` has its row in ``rows``."""
    bar.set_postfix_str(_tally(ids, rows), refresh=False)
    bar.update()


def _tally(ids, rows) -> str:
    done = [rows[i] for i in ids if i in rows]
    failed = sum(not r.get("success") for r in done)
    return f"{len(done) - failed} ok, {failed} failed"


# -- the run table -------------------------------------------------------------------------------

TABLE = "runs.parquet"
_JSON = {b"encoding": b"json"}  # the field metadata of a column stored as JSON text


def to_arrow(rows: list[dict]):
    """The rows as a :class:`pyarrow.Table`: their union of columns in order of first appearance,
    a value a row lacks as null.

    Arrow types each column from all its values (int, float, bool, string, lists of them). A
    column of mappings (``weights``, ``budgets``, ``perturb``) or of mixed kinds is JSON text
    instead, marked in its field's metadata: Arrow's structs would give every mapping the keys of
    all the others, and mixed kinds have no type.
    """
    import pyarrow as pa

    fields, arrays = [], []
    for name in dict.fromkeys(k for row in rows for k in row):
        values = [row.get(name) for row in rows]
        try:
            array = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            array = None
        if array is None or _holds_struct(array.type):
            array = pa.array([None if v is None else json.dumps(plain(v)) for v in values], pa.string())
            fields.append(pa.field(name, pa.string(), metadata=_JSON))
        else:
            fields.append(pa.field(name, array.type))
        arrays.append(array)
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def _holds_struct(kind) -> bool:
    import pyarrow as pa

    if pa.types.is_struct(kind):
        return True
    return pa.types.is_list(kind) and _holds_struct(kind.value_type)


def table_bytes(rows: list[dict]) -> bytes:
    """The rows as a Parquet file (:func:`to_arrow`)."""
    import pyarrow.parquet as pq

    buffer = io.BytesIO()
    pq.write_table(to_arrow(rows), buffer)
    return buffer.getvalue()


def read_table(path):
    """A run table (``runs.parquet``) as a :class:`pandas.DataFrame`, one row per finished run.

    Its columns keep the types they were written with (pandas' Arrow dtypes): an int column
    stays int and a bool column bool, a missing value is ``<NA>``, a list is a list, and the
    JSON columns (:func:`to_arrow`) are decoded to their dicts and lists.
    """
    import pandas as pd
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    frame = table.to_pandas(types_mapper=pd.ArrowDtype)
    for field in table.schema:
        if field.metadata == _JSON:
            frame[field.name] = [None if v is None else json.loads(v) for v in table[field.name].to_pylist()]
    return frame


def export_csv(out, to=None) -> Path:
    """Write the run table of the sweep in ``out`` as CSV, atomically, to ``to`` (default
    ``out/runs.csv``); lists and mappings as JSON, a missing value an empty cell. Returns its path."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(Path(out) / TABLE)
    frame = table.to_pandas(types_mapper=pd.ArrowDtype)
    for field in table.schema:
        if pa.types.is_list(field.type):
            frame[field.name] = [None if v is None else json.dumps(v) for v in table[field.name].to_pylist()]
    return write_atomic(Path(to) if to is not None else Path(out) / "runs.csv", frame.to_csv(index=False))


class SweepDir:
    """The output folder of a sweep, locked against a second sweep writing it."""

    def __init__(self, out, plan: dict, resume: bool):
        self.out = Path(out)
        if self.out.exists() and not self.out.is_dir():
            raise OutputError(errno.ENOTDIR, f"{self.out}: a file is in the way")
        self._lock = FileLock(self.out / ".sweep.lock", blocking=False)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self._lock.acquire()
        except Timeout:
            raise OutputError(errno.EBUSY, f"{self.out}: another getup sweep is writing it") from None
        except OSError as err:
            raise OutputError.from_oserror(self.out, err) from None
        try:
            self._check(plan, resume)
        except BaseException:
            self.close()
            raise

    def _check(self, plan: dict, resume: bool) -> None:
        path = self.out / "sweep.json"
        self.plan = None  # written by :meth:`start`, once the cluster is up
        if path.exists():
            if not resume:
                raise ValueError(f"{self.out} already holds a sweep: resume it (--resume) or choose another --out")
            old = json.loads(path.read_text())
            if old != json.loads(dumps_json(plan)):
                raise ValueError(f"{self.out} holds another sweep (its task or runs differ from these): "
                                 "choose another --out to run this one")
        else:
            if any((self.out / name).exists() for name in ("runs", TABLE, "runs.csv")):
                raise ValueError(f"{self.out} holds runs without sweep.json: choose another --out")
            self.plan = plan

    def start(self) -> None:
        """Write the plan (a new sweep) and the runs' folder."""
        try:
            (self.out / "runs").mkdir(exist_ok=True)
        except OSError as err:
            raise OutputError.from_oserror(self.out / "runs", err) from None
        if self.plan is not None:
            write_json(self.out / "sweep.json", self.plan)
            self.plan = None

    def finished(self) -> dict[str, dict]:
        """The rows on disk, by run id."""
        rows = {}
        for path in sorted((self.out / "runs").glob("*/row.json")):
            try:
                rows[path.parent.name] = json.loads(path.read_text())
            except ValueError:
                continue  # unreadable: the run is solved again (write_atomic never leaves one half-written)
        return rows

    def record(self, rid: str, row: dict, result) -> None:
        folder = self.out / "runs" / rid
        if result is not None:
            result.save(folder)
            row["result"] = f"runs/{rid}"
        else:
            folder.mkdir(exist_ok=True)
            row["result"] = ""
        write_json(folder / "row.json", row)  # last: a row on disk means the run is finished

    def write_table(self, rows: list[dict]) -> Path:
        return write_atomic(self.out / TABLE, table_bytes(rows))

    def close(self) -> None:
        self._lock.release()


def sweep(task, grid: dict | None = None, out=None, runs: list[dict] | None = None, base: dict | None = None,
          scheduler: str | None = None, workers: int | None = None, resume: bool = False, progress: bool = True,
          client=None, model=None) -> list[dict]:
    """Solve ``task`` for every combination of ``grid`` (and every dict of ``runs``) on Dask.

    Parameters
    ----------
    task
        A built-in task's name (its postures are searched again when a run changes the contact or
        the feet), an :class:`ocp.Task` (kept as it is, on ``model``) or a TOML task file (its
        task on its robot).
    grid
        {name: values} over :data:`GRID_NAMES`: weights, contact and foot parameters, T, N,
        backend, transcription, contacts, inactive, mode ("PS+D" or "D"), max_iter.
    out
        The sweep's folder (see the module for what it holds).
    runs
        Explicit runs, each a dict of grid names and of ``weights`` ({term: weight}),
        ``budgets`` ([{"weights": ..., "limit": ...}]), ``guess`` (a saved Result's folder,
        relative to ``out``) or ``perturb`` ({"seed", "scale"}: :func:`perturbed_guess`).
    base
        Settings every run has unless it sets them (default: pinocchio, midpoint, augmented,
        minimal, PS+D).
    scheduler, workers
        A Dask scheduler's address, or the number of local workers (default: one per core).
    resume
        Continue the sweep in ``out``, skipping every run that has a row.
    client
        An existing ``distributed.Client`` to use instead (``scheduler`` and ``workers`` ignored).
    model
        The :class:`robot.Model` a Task is solved on (a user's robot); None: the humanoid of each
        run's ``backend`` setting, which a given model replaces (so no run may set it).

    Returns
    -------
    list of dict
        Every row, in the order of the runs.
    """
    if out is None:
        raise ValueError("sweep needs an output folder (out=...)")
    from ocp import catalog

    task_file = None
    if catalog.kind(task) == "file":  # the one error for a task that is none of these
        if model is not None:
            raise ValueError(f"{task}: a task file brings its own robot; model= is for an ocp.Task")
        task_file = task
        task, model = catalog.resolve(task)
    own_backend = "backend" in (base or {})
    base = {**DEFAULTS, **{k: check_value(k, v) for k, v in (base or {}).items() if k not in EXTRA},
            **{k: v for k, v in (base or {}).items() if k in EXTRA}}
    planned = combinations(check_grid(grid)) if grid else []
    for extra in runs or ():
        unknown = [k for k in extra if k not in GRID_NAMES and k not in EXTRA]
        if unknown:
            raise ValueError(f"run {extra} has unknown setting(s) {unknown}; known: {', '.join([*GRID_NAMES, *EXTRA])}")
        planned.append({k: (v if k in EXTRA else check_value(k, v)) for k, v in extra.items()})
    if not planned:
        raise ValueError("a sweep needs a grid or runs")
    if model is not None:
        if isinstance(task, str):
            raise ValueError("model= is for a Task of your own; a built-in task's name runs on the humanoid")
        if own_backend or any("backend" in s for s in planned):
            raise ValueError(f"the sweep runs on the given model {model.name!r}: its runs cannot set a backend")
        base["backend"] = model.backend  # the table says which dynamics ran
    key = _task_key(task)
    settings = [{**base, **s} for s in planned]
    ids = [run_id(key, s) for s in settings]
    if len(set(ids)) != len(ids):
        raise ValueError("two runs of the sweep have the same settings")
    plan = {"task": task if isinstance(task, str) else task.to_dict(), "runs": [{"run": i, **s} for i, s in
                                                                                 zip(ids, settings)]}
    folder = SweepDir(out, plan, resume)
    try:
        rows = folder.finished()
        todo = [(i, s) for i, s in zip(ids, settings) if i not in rows]
        if progress and len(todo) < len(ids):
            print(f"resuming {out}: {len(ids) - len(todo)} of {len(ids)} runs have finished", file=sys.stderr)
        ordered = lambda: [rows[i] for i in ids if i in rows]  # noqa: E731
        if not todo:
            folder.start()
            folder.write_table(ordered())
        else:
            with (contextlib.nullcontext(client) if client is not None else dask_client(scheduler, workers)) as dask:
                folder.start()  # only now: a sweep that cannot start leaves no plan behind
                folder.write_table(ordered())
                with progress_bar(ids, rows, enabled=progress) as bar:
                    _run_all(dask, task, todo, folder, rows, ids, bar, ordered, model, task_file)
        return ordered()
    finally:
        folder.close()


def _run_all(client, task, todo, folder: SweepDir, rows: dict, ids: list, bar, ordered, model=None,
             task_file=None) -> None:
    from distributed import as_completed

    from ocp import catalog
    from ocp.result import Result

    index = {i: n for n, i in enumerate(ids)}
    # sent once: every run on a worker gets the same model object (and so its built NLPs)
    shared = client.scatter(model, broadcast=True) if model is not None else None
    futures = {}
    for rid, s in todo:
        guess = Result.load(folder.out / s["guess"]) if s.get("guess") else None
        future = client.submit(execute, task, s, guess, shared, key=f"getup-run-{rid}", pure=False)
        futures[future] = (rid, s)
    try:
        for future in as_completed(futures):
            rid, s = futures.pop(future)
            try:
                row, result = future.result()
            except Exception as err:  # noqa: BLE001 (the worker died or Dask failed: a failed row)
                row, result = {"success": False, "status": f"error: {type(err).__name__}: {err}"}, None
            future.release()
            row = {"run": rid, "index": index[rid], **s, **row}
            if result is not None and task_file is not None:
                catalog.remember(result, task_file)  # `getup check` of a run rebuilds its robot from it
            folder.record(rid, row, result)
            rows[rid] = row
            folder.write_table(ordered())
            advance(bar, ids, rows)
    except BaseException:
        for future in futures:
            future.cancel()
        raise


__all__ = ["CHOICES", "GRID_NAMES", "TABLE", "advance", "check_grid", "combinations", "dask_client", "describe",
           "execute", "export_csv", "parse_grid", "perturbed_guess", "progress_bar", "read_table", "run_id", "sweep",
           "table_bytes", "to_arrow"]
