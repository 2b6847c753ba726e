"""The solution of a task as plain, time-major arrays, with save, load, sampling and validation."""

from __future__ import annotations

import io
import json
import sys
import zipfile
from dataclasses import asdict, dataclass, field, fields
from functools import lru_cache
from pathlib import Path

import numpy as np

#: Version of result.json; 1 had no "schema" key (and no definition, model, grids), 2 named two arrays
#: after the humanoid: "hinge" (now base_reaction) and "foot_margins" (now constraints["foot"]).
SCHEMA = 4  # 4: series (an executed motion's measurements)
CONSTRAINT = "constraint:"  # prefix of a constraint term's array in result.npz and in grids
SERIES = "series:"  # prefix of a measured series in result.npz and in grids


@dataclass
class Phase:
    """One solver run (Ipopt or FATROP): pseudo-static or dynamic."""

    name: str
    status: str
    success: bool
    iterations: int
    wall_time: float  # s, wall time of the solver call
    build_time: float  # s, outside the solver call: building (when not cached), packing, reading out
    timings: dict = field(default_factory=dict)  # casadi's t_wall_* (s) and n_call_* statistics of the solver call


@lru_cache(maxsize=1)
def _versions() -> tuple:
    # From the installed distributions' folders, named {name}-{version}.dist-info by the wheel
    # format: what importlib.metadata reads too, whose import alone takes 20 ms of every solve.
    wanted = {"getup_trajopt": "getup-trajopt", "casadi": "casadi", "pin": "pin", "numpy": "numpy"}
    found = {}
    for folder in sys.path:
        for info in Path(folder or ".").glob("*.dist-info") if Path(folder or ".").is_dir() else ():
            name, _, version = info.name[:-len(".dist-info")].partition("-")
            name = name.lower().replace("-", "_").replace(".", "_")
            if name in wanted and wanted[name] not in found:  # the first on sys.path is the one imported
                found[wanted[name]] = version
    return tuple((name, found.get(name, "not installed")) for name in wanted.values())


def versions() -> dict[str, str]:
    """Versions of what a Result depends on (read once per process)."""
    return dict(_versions())


@dataclass
class Result:
    """A solved (or failed) task.

    Arrays (time-major; N intervals, nq joints, P points):

    - ``t`` (N+1,): node times, s; ``q``, ``v`` (N+1, nq): rad, rad/s;
    - ``u`` (N, nq): torques on each interval, N m;
    - ``forces`` (N, P, 2): contact force [tangential, normal] on every point on each interval,
      N (zero for points without contact);
    - ``base_reaction`` (N, 2): the ground's force [tangential, normal] on the fixed base (the
      humanoid's feet, through its ankle), from the whole body's balance, N;
    - ``points`` (N+1, 2, P): positions of the points, m;
    - ``constraints``: {term name: values}, each path-constraint term that reports (its
      ``report``, e.g. the humanoid's ``foot``: (N, 5), the margins that must be >= 0), on the
      term's grid;
    - ``series``: {name: values}, what an engine measured along an executed motion (MuJoCo's
      foot pose, sole forces, centre of pressure: :mod:`ocp.engines.mujoco`), (N+1, k) on the
      nodes or (N, k) on the intervals; their columns are named in ``validation["engine"]``.

    ``grids`` names the time grid of each array (``times(name)`` gives its times and
    ``sample(t)`` the values at any time, by the transcription's own interpolation);
    ``costs`` holds each cost term by name (L_u, L_qd, L_qdd, L_yH); ``phases`` each solver run;
    ``definition`` the whole task, ``model`` the robot (its URDF text, to redraw it anywhere),
    ``options`` the formulation and solver options, ``versions`` the packages.
    """

    ARRAYS = ("t", "q", "v", "u", "forces", "base_reaction", "points")

    task: str
    backend: str
    options: dict
    point_names: tuple[str, ...]
    active: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    base_reaction: np.ndarray
    points: np.ndarray
    costs: dict
    phases: list[Phase]
    validation: dict = field(default_factory=dict)
    definition: object = None  # the ocp.Task solved (None for a result of schema 1)
    model: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)
    grids: dict = field(default_factory=dict)
    constraints: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True when every phase converged and the validation passed."""
        return bool(self.phases) and all(p.success for p in self.phases) and bool(self.validation.get("ok", False))

    @property
    def status(self) -> str:
        return self.phases[-1].status if self.phases else "not solved"

    @property
    def failure(self) -> str:
        """Why the Result is not a success ("" when it is): the solver's status, or the validation's notes."""
        if self.success:
            return ""
        if not self.phases or not all(p.success for p in self.phases):
            return self.status
        notes = self.validation.get("notes") or ["not validated"]
        return "validation failed: " + "; ".join(notes)

    @property
    def iterations(self) -> int:
        return sum(p.iterations for p in self.phases)

    @property
    def solve_time(self) -> float:
        return sum(p.wall_time for p in self.phases)

    @property
    def total_cost(self) -> float:
        """The motion's cost: the sum of its cost terms (``costs``), what every comparison of two
        motions compares."""
        return float(sum(self.costs.values()))

    @property
    def transcription(self):
        from ocp.transcriptions import transcription

        return transcription(self.options.get("transcription", "midpoint"),
                             **self.options.get("transcription_options", {}))

    def array(self, name: str) -> np.ndarray:
        """An array by name: one of :attr:`ARRAYS`, ``"constraint:<term>"`` or ``"series:<name>"``."""
        if name.startswith(CONSTRAINT):
            return self.constraints[name[len(CONSTRAINT):]]
        if name.startswith(SERIES):
            return self.series[name[len(SERIES):]]
        return getattr(self, name)

    def _grid(self, name: str) -> str:
        default = "nodes" if name in ("t", "q", "v", "points") else "intervals"  # schema 1: midpoint
        return self.grids.get(name, default)

    def times(self, name: str) -> np.ndarray:
        """Times (s) of the array ``name`` (``"u"``, ``"forces"``, ...)."""
        return self.transcription.times(self._grid(name), self.t)

    def sample(self, t, names=("q", "v", "u", "forces", "points")) -> dict[str, np.ndarray]:
        """The arrays ``names`` at times ``t`` (s), by the transcription's interpolation."""
        wanted = list(dict.fromkeys([*names, "q", "v"]))  # a scheme's interpolation of q may need v
        values = {k: self.array(k) for k in wanted}
        out = self.transcription.sample(values, {k: self._grid(k) for k in wanted}, self.t, t)
        return {k: out[k] for k in names}

    def blocks(self) -> dict[str, np.ndarray]:
        """The NLP variable blocks this Result determines, by name, to start another solve from:
        q, v, u and the contact forces of every point (``forces``)."""
        return {"q": self.q, "v": self.v, "u": self.u, "forces": self.forces}

    def summary(self) -> str:
        phases = " + ".join(f"{p.name} {p.iterations} it {p.wall_time:.2f} s ({p.status})" for p in self.phases)
        halved = self.options.get("halved")
        if halved:  # multiple shooting's inaccurate intervals, halved before its dynamic phase
            phases += f" on {self.options.get('N')} intervals ({halved['halved']} of {halved['intervals']} halved)"
        total = self.total_cost
        shares = ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in self.costs.items()) if total else ""
        v = self.validation
        nan = float("nan")
        terms = self.definition.constraints if self.definition is not None else ()
        reports = "".join(f"{t.report.removeprefix('min_').replace('_', ' ')} {_num(v.get(t.report), nan):.3g}, "
                          for t in terms if t.report)  # what each constraint term reports, e.g. "foot margin"
        text = (
            f"{self.task} [{self.backend}, {self.options.get('contacts')}, {self.options.get('inactive')}, "
            f"{'PS+D' if self.options.get('pseudo_static') else 'D'}"
            f"{', ' + self.options['solver'] if self.options.get('solver', 'ipopt') != 'ipopt' else ''}]: "
            f"{'success' if self.success else 'FAILED'}; {phases}; cost {total:.4g} ({shares}); "
            f"defect {_num(v.get('max_defect'), nan):.1e}, {reports}"
            f"penetration {1000 * _num(v.get('max_penetration'), nan):.1f} mm "
            f"(other points {1000 * _num(v.get('max_inactive_penetration'), nan):.1f} mm)"
        )
        fidelity = v.get("fidelity")
        if fidelity:
            text += f"; re-integrated: largest interval error {1000 * _num(fidelity.get('max_angle_error'), nan):.3g} mrad"
        if v.get("notes"):
            text += "; " + "; ".join(v["notes"])
        return text

    # -- persistence ------------------------------------------------------------------------

    def save(self, directory: str | Path) -> Path:
        """Write ``result.npz`` (arrays) and ``result.json`` (everything else) into ``directory``,
        atomically: a reader sees the old result or the new one, never a mix."""
        from ocp.storage import dumps_json, staged, write_atomic

        meta = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in (*self.ARRAYS, "constraints", "series")}
        meta["phases"] = [asdict(p) for p in self.phases]
        meta["definition"] = self.definition.to_dict() if self.definition is not None else None
        meta = {"schema": SCHEMA, **meta, "success": self.success}
        text = dumps_json(meta)
        directory = Path(directory)
        arrays = io.BytesIO()
        np.savez(arrays, **{k: getattr(self, k) for k in self.ARRAYS},
                 **{CONSTRAINT + name: values for name, values in self.constraints.items()},
                 **{SERIES + name: values for name, values in self.series.items()})
        with staged(directory, replaces={"result.npz", "result.json"}) as stage:
            write_atomic(stage / "result.npz", arrays.getvalue())  # errors name the file and the reason
            write_atomic(stage / "result.json", text)
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> "Result":
        """Read a Result written by :meth:`save` (this schema or an older one); errors name the
        missing or corrupt file or field."""
        directory = Path(directory)
        meta_path, arrays_path = directory / "result.json", directory / "result.npz"
        if not directory.is_dir():
            raise FileNotFoundError(f"not a saved Result: {directory} is not a folder")
        for path in (meta_path, arrays_path):
            if not path.is_file():
                raise FileNotFoundError(f"not a saved Result: {path} is missing")
        try:
            meta = json.loads(meta_path.read_text())
        except (ValueError, UnicodeDecodeError) as err:
            raise ValueError(f"corrupt Result: {meta_path} is not JSON ({err})") from None
        try:
            with np.load(arrays_path) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as err:
            raise ValueError(f"corrupt Result: cannot read {arrays_path} ({err})") from None
        arrays = _renamed(meta, arrays) if isinstance(meta, dict) and meta.get("schema", 1) in (1, 2) else arrays
        missing = [k for k in cls.ARRAYS if k not in arrays]
        if missing:
            raise ValueError(f"corrupt Result: {arrays_path} has no array(s) {missing}")
        constraints = {k[len(CONSTRAINT):]: v for k, v in arrays.items() if k.startswith(CONSTRAINT)}
        series = {k[len(SERIES):]: v for k, v in arrays.items() if k.startswith(SERIES)}
        arrays = {k: arrays[k] for k in cls.ARRAYS}
        return cls._from_parts(meta, {**arrays, "constraints": constraints, "series": series}, meta_path)

    @classmethod
    def _from_parts(cls, meta, arrays: dict, source) -> "Result":
        if not isinstance(meta, dict):
            raise ValueError(f"corrupt Result: {source} holds a JSON {type(meta).__name__}, not an object")
        meta = dict(meta)
        schema = meta.pop("schema", 1)
        if schema not in range(1, SCHEMA + 1):
            raise ValueError(f"{source} has result schema {schema}; this getup reads schemas 1 to {SCHEMA}")
        meta.pop("success", None)
        names = {f.name for f in fields(cls)} - set(cls.ARRAYS) - {"constraints", "series"}
        required = ("task", "backend", "options", "point_names", "active", "costs", "phases")
        missing = [k for k in required if k not in meta]
        if missing:
            raise ValueError(f"corrupt Result: {source} has no field(s) {missing}")
        unknown = sorted(set(meta) - names)
        if unknown:
            raise ValueError(f"corrupt Result: {source} has unknown field(s) {unknown}")
        try:
            meta["phases"] = [Phase(**p) for p in meta["phases"]]
        except TypeError as err:
            raise ValueError(f"corrupt Result: a phase in {source} is malformed ({err})") from None
        meta["point_names"], meta["active"] = tuple(meta["point_names"]), tuple(meta["active"])
        for name in meta["active"]:  # drawing and validation look each one up among the points
            if name not in meta["point_names"]:
                raise ValueError(f"corrupt Result: {source}: active point {name!r} is not one of the Result's "
                                 f"points ({', '.join(map(str, meta['point_names']))})")
        if meta.get("definition") is not None:
            from ocp.tasks import Task

            meta["definition"] = Task.from_dict(meta["definition"])
        meta["validation"] = {k: (np.inf if v is None and k.startswith("min_") else v)
                              for k, v in meta.get("validation", {}).items()}
        if schema < 3:
            meta["grids"] = {_NEW_NAMES.get(k, k): g for k, g in (meta.get("grids") or {}).items()
                             if k != "foot_margins"}
        result = cls(**meta, **arrays)
        result._check_shapes(source)
        return result

    def _check_shapes(self, source) -> None:
        n = self.t.shape[0] if self.t.ndim == 1 else -1
        nq, P = (self.q.shape[1] if self.q.ndim == 2 else -1), len(self.point_names)
        expected = {"t": (n,), "q": (n, nq), "v": (n, nq), "u": (n - 1, nq), "forces": (n - 1, P, 2),
                    "base_reaction": (n - 1, 2), "points": (n, 2, P)}
        for name, shape in expected.items():
            if getattr(self, name).shape != shape or n < 2:
                raise ValueError(f"corrupt Result: {source}: {name} has shape {getattr(self, name).shape}, "
                                 f"expected {shape}")
        for kind, arrays in (("constraint", self.constraints), ("series", self.series)):
            for name, values in arrays.items():
                if values.ndim != 2 or values.shape[0] not in (n - 1, n):
                    raise ValueError(f"corrupt Result: {source}: {kind} {name!r} has shape {values.shape}")


_NEW_NAMES = {"hinge": "base_reaction"}  # schema 2's array names, renamed in schema 3


def _renamed(meta: dict, arrays: dict) -> dict:
    """Schema 1 and 2 arrays under schema 3's names: "hinge" is the base reaction, and
    "foot_margins" the values of the task's reporting constraint term (the humanoid's feet)."""
    arrays = {_NEW_NAMES.get(k, k): v for k, v in arrays.items()}
    margins = arrays.pop("foot_margins", None)
    if margins is not None and margins.ndim == 2 and margins.shape[1]:
        terms = (meta.get("definition") or {}).get("constraints") or []
        name = next((t.get("name", "foot") for t in terms if t.get("type") == "FootConstraint"), "foot")
        arrays[CONSTRAINT + name] = margins
    return arrays


def _num(value, default: float) -> float:
    return default if value is None else float(value)
