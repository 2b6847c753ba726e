"""A roadmap of postures that can be held still, joined by short optimal motions (PRM).

Nodes are statically feasible postures (:mod:`ocp.planner.statics`). An edge i -> j is the
optimal motion of a short local problem from posture i to posture j at rest: the task's own
model, contact law, costs and constraints on ``N`` intervals (:data:`EDGE_INTERVALS`), with a
duration from the distance between the two (:func:`duration`). Its weight is that motion's cost;
a local solve that fails, or whose motion does not pass validation, is an edge that is not
there. Edges are directed (getting up and lying down cost differently), and every connection is
solved both ways.

The distance between two postures is the root mean square displacement of the robot's points
and link centres of mass (m): a metric in the plane the robot moves in, so that turning the
whole body about its base counts for more than bending a wrist, and a duration follows from it
at a typical speed.

A roadmap lives in a folder (:meth:`Roadmap.save`, :meth:`Roadmap.load`): ``roadmap.json``
(the task it was built for, its settings, the postures' labels and contacts, every edge tried),
``postures.npz`` (the postures) and ``motions.npz`` (each edge's motion), each rewritten
atomically, so a later query reuses it and grows it.
"""

from __future__ import annotations

import hashlib
import heapq
import io
import json
import math
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from ocp.storage import dumps_json, write_atomic

SCHEMA = 1
#: Intervals of an edge's local problem.
EDGE_INTERVALS = 20
#: Typical speed (m/s of the point displacement) and shortest duration (s) of an edge: the four
#: benchmark tasks move their points 0.9 to 1.4 m (RMS) in 5 s.
SPEED, SHORTEST = 0.25, 0.5


def duration(distance: float, speed: float = SPEED, shortest: float = SHORTEST) -> float:
    """An edge's duration, s: the distance at ``speed``, at least ``shortest``."""
    return max(shortest, distance / speed)


def features(model, q) -> np.ndarray:
    """Positions of the points and link centres of mass at each posture of ``q`` (n, nq): (n, 2K)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    points = np.array(model.points.map(n)(q.T)).reshape(2, n, model.n_points)  # n blocks of 2 x P
    coms = [np.array(f.map(n)(q.T)).T for f in model.links.coms]  # each (n, 2)
    return np.concatenate([points.transpose(1, 0, 2).reshape(n, -1), *coms], axis=1)


def distances(fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """RMS displacement (m) between every row of ``fa`` (n, 2K) and every row of ``fb`` (m, 2K): (n, m)."""
    k = fa.shape[1] // 2
    return np.sqrt(((fa[:, None, :] - fb[None, :, :]) ** 2).sum(axis=2) / k)


def prm_star_neighbours(n: int, dimension: int) -> int:
    """PRM*'s number of nearest neighbours for n postures in ``dimension`` joints (Karaman and
    Frazzoli 2011): k = ceil(e (1 + 1/d) log n), which keeps the roadmap asymptotically optimal."""
    return max(1, math.ceil(math.e * (1 + 1 / dimension) * math.log(max(n, 2))))


@dataclass
class Edge:
    """A local motion i -> j: its duration T (s), whether it was found, its cost and status, and
    its motion (q, v on N + 1 nodes, u on N intervals) when found."""

    i: int
    j: int
    T: float
    success: bool
    cost: float
    status: str
    time: float = 0.0
    q: np.ndarray | None = field(default=None, repr=False)
    v: np.ndarray | None = field(default=None, repr=False)
    u: np.ndarray | None = field(default=None, repr=False)


def task_key(task) -> str:
    """What a roadmap depends on in a task: everything but its name, ends, grid and horizon."""
    data = {k: v for k, v in task.to_dict().items() if k not in ("name", "start", "goal", "N", "T", "grid")}
    return hashlib.sha256(dumps_json(data).encode()).hexdigest()[:16]


# -- solving an edge (on a Dask worker, or here) --------------------------------------------------

def solve_edge(task, model, start, goal, T: float) -> dict:
    """The local problem from ``start`` to ``goal`` (at rest) in ``T`` s: {success, cost, status,
    time, q, v, u}; any error is a failed edge naming it."""
    from ocp.formulation import pseudo_static_default
    from ocp.inputs import Boundary, Values
    from ocp.problem import Problem

    t0 = time.perf_counter()
    try:  # a Problem is cheap: its NLP is built once per structure and process (ocp.problem's cache)
        result = Problem(task, model).solve(Values(T=T), Boundary(start=tuple(start), goal=tuple(goal)),
                                            pseudo_static=pseudo_static_default(task, model))
    except Exception as err:  # noqa: BLE001 (a failed local solve is a missing edge, never the planner's end)
        return {"success": False, "cost": math.inf, "status": f"error: {type(err).__name__}: {err}",
                "time": time.perf_counter() - t0}
    out = {"success": result.success, "cost": result.total_cost,
           "status": result.status if result.success else result.failure, "time": time.perf_counter() - t0}
    if result.success:
        out.update(q=result.q, v=result.v, u=result.u)
    return out


class LocalRunner:
    """Solves edges one after another in this process (no Dask): small roadmaps and tests."""

    def run(self, task, model, jobs, deadline: float | None = None):
        for job in jobs:
            if deadline is not None and time.monotonic() > deadline:
                return
            yield job, solve_edge(task, model, *job[2:])


class DaskRunner:
    """Solves edges on a Dask client's workers, as the sweeps do; yields them as they finish."""

    def __init__(self, client):
        self.client = client
        self._shared = {}

    def run(self, task, model, jobs, deadline: float | None = None):
        from distributed import as_completed

        if id(model) not in self._shared:  # sent once: each worker keeps one model and its built NLPs
            self._shared[id(model)] = self.client.scatter(model, broadcast=True)
        shared = self._shared[id(model)]
        futures = {self.client.submit(solve_edge, task, shared, *job[2:], pure=False): job for job in jobs}
        try:
            for future in as_completed(futures):
                job = futures.pop(future)
                out = future.result()
                future.release()
                yield job, out
                if deadline is not None and time.monotonic() > deadline:
                    return
        finally:
            for future in futures:
                future.cancel()


# -- the roadmap ----------------------------------------------------------------------------------

class Roadmap:
    """Postures (``q`` (n, nq), each with a label and the contacts it touches with) and the
    edges tried between them, for one task's model, contacts and terms (see the module).

    Parameters
    ----------
    task, model
        The task whose statics and terms the roadmap serves (its ends, N and T do not matter).
    edge_intervals, speed, shortest
        The local problems' intervals, and the duration of an edge (:func:`duration`).
    """

    def __init__(self, task, model, edge_intervals: int = EDGE_INTERVALS, speed: float = SPEED,
                 shortest: float = SHORTEST):
        from ocp.planner.statics import Statics

        self.task, self.model = task, model
        self.edge_intervals, self.speed, self.shortest = edge_intervals, speed, shortest
        self.statics = Statics(task, model)
        self.edge_task = replace(task, name=f"{task.name}_edge", N=edge_intervals, grid=None)
        self.q = np.zeros((0, model.nq))
        self.labels: list[str] = []
        self.contacts: list[tuple[str, ...]] = []
        self.edges: dict[tuple[int, int], Edge] = {}
        self._features = np.zeros((0, 0))
        self.build_time = 0.0  # seconds spent growing it, over every session

    def __len__(self) -> int:
        return self.q.shape[0]

    @property
    def found(self) -> list[Edge]:
        return [e for e in self.edges.values() if e.success]

    # -- nodes -----------------------------------------------------------------------------------

    def add(self, q, label: str = "sample") -> list[int]:
        """Add feasible postures ``q`` (n, nq) (checked: an infeasible one is an error); returns
        their indices. A posture already in the roadmap (within 1e-9 rad) is not added again."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        bad = ~self.statics.feasible(q)
        if bad.any():
            broken = self.statics.broken(q[np.argmax(bad)])
            raise ValueError(f"a roadmap posture must be statically feasible; one breaks {', '.join(broken)}")
        out, before = [], len(self)
        for row in q:
            same = np.flatnonzero(np.all(np.abs(self.q - row) < 1e-9, axis=1)) if len(self) else []
            if len(same):
                out.append(int(same[0]))
                continue
            self.q = np.vstack([self.q, row])
            self.labels.append(label)
            self.contacts.append(self.statics.touching(row))
            out.append(len(self) - 1)
        if len(self) > before:  # only the new postures' points are computed
            added = features(self.model, self.q[before:])
            self._features = added if before == 0 else np.vstack([self._features, added])
        return out

    def distance(self, i: int, j: int) -> float:
        return float(distances(self._features[[i]], self._features[[j]])[0, 0])

    def nearest(self, i: int, k: int) -> list[int]:
        """The ``k`` postures nearest to posture ``i`` (itself excluded)."""
        d = distances(self._features[[i]], self._features)[0]
        d[i] = np.inf
        order = np.argsort(d, kind="stable")
        return [int(j) for j in order[:k] if np.isfinite(d[j])]

    # -- edges -----------------------------------------------------------------------------------

    def connections(self, nodes, k: int | None = None) -> list[tuple]:
        """The edge jobs (i, j, start, goal, T) joining each of ``nodes`` to its ``k`` nearest
        postures both ways (default :func:`prm_star_neighbours`), leaving out edges already tried."""
        k = k or prm_star_neighbours(len(self), self.model.nq)
        jobs, seen = [], set(self.edges)
        for i in nodes:
            for j in self.nearest(i, k):
                for a, b in ((i, j), (j, i)):
                    if (a, b) not in seen:
                        seen.add((a, b))
                        T = duration(self.distance(a, b), self.speed, self.shortest)
                        jobs.append((a, b, self.q[a], self.q[b], T))
        return jobs

    def connect(self, jobs, runner, deadline: float | None = None, on_edge=None) -> int:
        """Solve edge ``jobs`` with ``runner`` (:class:`LocalRunner` or :class:`DaskRunner`) until
        done or ``deadline`` (time.monotonic()); returns the number solved. ``on_edge(edge)`` is
        called after each."""
        t0, count = time.perf_counter(), 0
        for (i, j, _, _, T), out in runner.run(self.edge_task, self.model, jobs, deadline):
            edge = Edge(i, j, T, bool(out["success"]), float(out["cost"]), out["status"], float(out["time"]),
                        out.get("q"), out.get("v"), out.get("u"))
            self.edges[(i, j)] = edge
            count += 1
            if on_edge is not None:
                on_edge(edge)
        self.build_time += time.perf_counter() - t0
        return count

    # -- queries ---------------------------------------------------------------------------------

    def path(self, source: int, target: int, without_nodes=frozenset(), without_edges=frozenset()):
        """The cheapest path source -> target over the edges found (Dijkstra), avoiding the postures
        ``without_nodes`` and the edges ``without_edges``: (postures, cost), or None when the
        roadmap does not join them."""
        adjacency: dict[int, list[tuple[int, float]]] = {}
        for e in self.found:
            if (e.i, e.j) not in without_edges and e.j not in without_nodes:
                adjacency.setdefault(e.i, []).append((e.j, e.cost))
        best, parent, heap = {source: 0.0}, {}, [(0.0, source)]
        while heap:
            cost, i = heapq.heappop(heap)
            if i == target:
                nodes = [i]
                while nodes[-1] != source:
                    nodes.append(parent[nodes[-1]])
                return nodes[::-1], cost
            if cost > best.get(i, math.inf):
                continue
            for j, w in adjacency.get(i, ()):
                if cost + w < best.get(j, math.inf):
                    best[j], parent[j] = cost + w, i
                    heapq.heappush(heap, (cost + w, j))
        return None

    def routes(self, source: int, target: int, k: int) -> list[tuple[list[int], float]]:
        """Up to ``k`` cheapest loopless paths source -> target, cheapest first (Yen 1971): the
        cheapest, then each next one branching off a previous one at one of its postures."""
        first = self.path(source, target)
        if first is None:
            return []
        found, candidates = [first], []
        while len(found) < k:
            last = found[-1][0]
            for n in range(len(last) - 1):
                root = last[:n + 1]
                cut = {(p[n], p[n + 1]) for p, _ in found if p[:n + 1] == root}
                spur = self.path(root[-1], target, frozenset(root[:-1]), cut)
                if spur is not None:
                    nodes = root[:-1] + spur[0]
                    cost = sum(self.edges[(a, b)].cost for a, b in zip(root, root[1:])) + spur[1]
                    if all(nodes != p for p, _ in found) and all(nodes != p for _, p in candidates):
                        heapq.heappush(candidates, (cost, nodes))
            if not candidates:
                break
            cost, nodes = heapq.heappop(candidates)
            found.append((nodes, cost))
        return found

    def stitched(self, nodes: list[int], task) -> dict:
        """The motion along the path ``nodes``, time-scaled onto ``task``'s grid and horizon: the
        blocks {"q", "v"} of a :class:`ocp.Guess`, and its own duration "T_path" (s)."""
        times, qs = [np.zeros(1)], [self.q[nodes[0]][None, :]]
        offset = 0.0
        for a, b in zip(nodes, nodes[1:]):
            e = self.edges[(a, b)]
            t = e.T * np.linspace(0.0, 1.0, e.q.shape[0])
            times.append(offset + t[1:])
            qs.append(e.q[1:])
            offset += e.T
        t, q = np.concatenate(times), np.vstack(qs)
        s = task.nodes
        out_q = np.column_stack([np.interp(s * offset, t, q[:, j]) for j in range(q.shape[1])])
        out_v = np.gradient(out_q, task.T * s, axis=0)
        out_v[0] = out_v[-1] = 0.0
        return {"q": out_q, "v": out_v, "T_path": offset}

    # -- the folder ------------------------------------------------------------------------------

    def save(self, folder) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        edges = sorted(self.edges.values(), key=lambda e: (e.i, e.j))
        meta = {"schema": SCHEMA, "task": self.task.to_dict(), "task_key": task_key(self.task),
                "model": self.model.name, "nq": self.model.nq, "edge_intervals": self.edge_intervals,
                "speed": self.speed, "shortest": self.shortest, "build_time": self.build_time,
                "labels": self.labels, "contacts": [list(c) for c in self.contacts],
                "edges": [{f.name: getattr(e, f.name) for f in fields(Edge) if f.name not in ("q", "v", "u")}
                          for e in edges]}
        motions = {f"{name}_{e.i}_{e.j}": getattr(e, name) for e in edges if e.success for name in ("q", "v", "u")}
        for name, arrays in (("postures.npz", {"q": self.q}), ("motions.npz", motions)):
            buffer = io.BytesIO()
            np.savez(buffer, **arrays)
            write_atomic(folder / name, buffer.getvalue())
        write_atomic(folder / "roadmap.json", dumps_json(meta))  # last: it names what the arrays hold
        return folder

    @classmethod
    def load(cls, folder, task, model) -> "Roadmap":
        """The roadmap saved in ``folder``, for ``task`` on ``model`` (an error names a roadmap
        built for another task or robot, and a missing or corrupt file)."""
        folder = Path(folder)
        path = folder / "roadmap.json"
        if not path.is_file():
            raise FileNotFoundError(f"not a roadmap: {path} is missing")
        try:
            meta = json.loads(path.read_text())
            with np.load(folder / "postures.npz") as data:
                q = data["q"]
            with np.load(folder / "motions.npz") as data:
                motions = {k: data[k] for k in data.files}
        except (OSError, ValueError, KeyError) as err:
            raise ValueError(f"corrupt roadmap in {folder}: {err}") from None
        if meta.get("schema") != SCHEMA:
            raise ValueError(f"{path}: roadmap schema {meta.get('schema')!r}, this version reads {SCHEMA}")
        if meta["model"] != model.name or meta["nq"] != model.nq:
            raise ValueError(f"{folder} is a roadmap of {meta['model']!r} ({meta['nq']} joints), not of "
                             f"{model.name!r} ({model.nq} joints)")
        if meta["task_key"] != task_key(task):
            raise ValueError(f"{folder} is a roadmap for other contacts, costs or constraints than task "
                             f"{task.name!r}'s (built for {meta['task']['name']!r}): use another --roadmap folder")
        roadmap = cls(task, model, meta["edge_intervals"], meta["speed"], meta["shortest"])
        roadmap.q = np.asarray(q, dtype=float).reshape(-1, model.nq)
        roadmap.labels, roadmap.contacts = list(meta["labels"]), [tuple(c) for c in meta["contacts"]]
        if not (len(roadmap.labels) == len(roadmap.contacts) == len(roadmap)):
            raise ValueError(f"corrupt roadmap in {folder}: {len(roadmap)} postures, {len(roadmap.labels)} labels")
        roadmap._features = features(model, roadmap.q)
        roadmap.build_time = float(meta.get("build_time", 0.0))
        for e in meta["edges"]:
            e = {**e, "cost": math.inf if e["cost"] is None else e["cost"]}
            edge = Edge(**e)
            if edge.success:
                edge.q, edge.v, edge.u = (motions[f"{name}_{edge.i}_{edge.j}"] for name in ("q", "v", "u"))
            roadmap.edges[(edge.i, edge.j)] = edge
        return roadmap


__all__ = ["EDGE_INTERVALS", "DaskRunner", "Edge", "LocalRunner", "Roadmap", "distances", "duration", "features",
           "prm_star_neighbours", "solve_edge", "task_key"]
