"""The solution of a task as plain, time-major arrays, with save, load and validation."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

ARRAYS = ("t", "q", "v", "u", "forces", "hinge", "foot_margins", "points")


@dataclass
class Phase:
    """One Ipopt run: pseudo-static or dynamic."""

    name: str
    status: str
    success: bool
    iterations: int
    wall_time: float  # s, wall time of the Ipopt call
    build_time: float  # s, building the NLP and the solver
    timings: dict = field(default_factory=dict)  # Ipopt's t_wall_* statistics, s


@dataclass
class Result:
    """A solved (or failed) task.

    Arrays (time-major; N intervals, nq joints, P points):

    - ``t`` (N+1,): node times, s; ``q``, ``v`` (N+1, nq): rad, rad/s;
    - ``u`` (N, nq): torques on each interval, N m;
    - ``forces`` (N, P, 2): contact force [tangential, normal] on every point at each interval
      midpoint, N (zero for points without contact);
    - ``hinge`` (N, 2): ground reaction on the feet through the ankle hinge, N;
    - ``foot_margins`` (N, 5): the foot constraints as values that must be >= 0 (normal force,
      two friction-cone sides, toe and heel centre-of-pressure limits), N and N m;
    - ``points`` (N+1, 2, P): positions of the points, m.

    ``costs`` holds each cost term (L_u, L_qd, L_qdd, L_yH); ``phases`` each Ipopt run.
    """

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
    hinge: np.ndarray
    foot_margins: np.ndarray
    points: np.ndarray
    costs: dict
    phases: list[Phase]
    validation: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True when every Ipopt phase converged and the validation passed."""
        return all(p.success for p in self.phases) and bool(self.validation.get("ok", False))

    @property
    def status(self) -> str:
        return self.phases[-1].status if self.phases else "not solved"

    @property
    def iterations(self) -> int:
        return sum(p.iterations for p in self.phases)

    @property
    def solve_time(self) -> float:
        return sum(p.wall_time for p in self.phases)

    def summary(self) -> str:
        phases = " + ".join(f"{p.name} {p.iterations} it {p.wall_time:.2f} s ({p.status})" for p in self.phases)
        total = sum(self.costs.values())
        shares = ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in self.costs.items()) if total else ""
        v = self.validation
        return (
            f"{self.task} [{self.backend}, {self.options.get('contacts')}, {self.options.get('inactive')}, "
            f"{'PS+D' if self.options.get('pseudo_static') else 'D'}]: "
            f"{'success' if self.success else 'FAILED'}; {phases}; cost {total:.4g} ({shares}); "
            f"defect {v.get('max_defect', float('nan')):.1e}, foot margin {v.get('min_foot_margin', float('nan')):.3g}, "
            f"penetration {1000 * v.get('max_penetration', float('nan')):.1f} mm "
            f"(other points {1000 * v.get('max_inactive_penetration', float('nan')):.1f} mm)"
        )

    # -- persistence ------------------------------------------------------------------------

    def save(self, directory: str | Path) -> Path:
        """Write ``result.npz`` (arrays) and ``result.json`` (everything else) into ``directory``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        np.savez(directory / "result.npz", **{k: getattr(self, k) for k in ARRAYS})
        meta = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ARRAYS}
        meta["phases"] = [asdict(p) for p in self.phases]
        meta["success"] = self.success
        (directory / "result.json").write_text(json.dumps(meta, indent=2, default=_json_default))
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> "Result":
        """Read a Result written by :meth:`save`; errors name the missing or corrupt file."""
        directory = Path(directory)
        meta_path, arrays_path = directory / "result.json", directory / "result.npz"
        for path in (meta_path, arrays_path):
            if not path.is_file():
                raise FileNotFoundError(f"not a saved Result: {path} is missing")
        try:
            meta = json.loads(meta_path.read_text())
            with np.load(arrays_path) as data:
                arrays = {k: data[k] for k in ARRAYS}
        except (ValueError, KeyError, OSError) as err:
            raise ValueError(f"corrupt Result in {directory}: {err}") from None
        meta.pop("success", None)
        meta["phases"] = [Phase(**p) for p in meta["phases"]]
        meta["point_names"] = tuple(meta["point_names"])
        meta["active"] = tuple(meta["active"])
        return cls(**meta, **arrays)


def _json_default(obj):
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"cannot store {type(obj).__name__} in result.json")
