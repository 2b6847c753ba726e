"""``ocp.plan``: a motion between two postures, searched over a roadmap and solved in full.

The thesis's hybrid of sampling-based planning and direct transcription (Section 1.1.2, Chapter
6): a roadmap of postures that can be held still (:mod:`ocp.planner.roadmap`) proposes routes,
each stitched into an initial guess for the whole task, which the usual :class:`ocp.Problem`
solves. Any-time: within a time budget, round after round, it solves the cheapest routes not yet
tried (Yen's k shortest paths, :data:`ROUTES` a round), then samples and connects more postures
(PRM*'s k nearest), and keeps the cheapest validated motion. The straight line between the ends
(today's initial guess) is the first candidate, so the planner is never worse than it where it
converges.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

#: Postures sampled (and projected) per round of growth.
BATCH = 16
#: Routes solved in full per round of growth at most, cheapest first.
ROUTES = 4
#: Relative cost decrease that makes a route or a motion a better one.
IMPROVEMENT = 1e-6
#: Largest joint motion (rad) a start or goal may need to be held still.
MAX_MOVE = math.radians(20.0)
#: Shares of the time left that the straight line's solve, and a round's edges, may use: the rest
#: is for the routes (a straight line that needs minutes would otherwise spend the whole budget,
#: and so would the first round's edges from an empty roadmap).
LINE_SHARE = 0.5
ROUND_SHARE = 0.5


def _ends(statics, start, goal, max_move: float):
    """The start and goal projected onto the postures that can be held still; errors name an end
    too far from any, and what it breaks."""
    ends = np.array([start, goal], dtype=float)
    if ends.shape != (2, statics.model.nq) or not np.all(np.isfinite(ends)):
        raise ValueError(f"start and goal must each be {statics.model.nq} finite joint angles, got "
                         f"{np.asarray(start).tolist()} and {np.asarray(goal).tolist()}")
    projected, ok = statics.project(ends)
    for label, target, q, fine in zip(("start", "goal"), ends, projected, ok):
        moved = np.abs(q - target)
        if not fine or moved.max() > max_move:
            j = int(np.argmax(moved))
            broken = ", ".join(statics.broken(target)) or "the joint bounds"
            prismatic = (statics.model.joint_kinds or ())[j:j + 1] == ("prismatic",)
            shown, most = ((f"{moved[j]:.3f} m", f"{max_move:.3g} m") if prismatic else
                           (f"{math.degrees(moved[j]):.1f} deg", f"{math.degrees(max_move):.0f} deg"))
            raise ValueError(
                f"the {label} posture cannot be held still (it breaks {broken}) and the nearest one that can "
                + (f"moves joint {statics.model.joint_label(j)} by {shown}, more than {most}" if fine
                   else "was not found"))
    return projected


def plan(task, start=None, goal=None, model=None, budget: float = 60.0, roadmap=None, workers: int | None = None,
         scheduler: str | None = None, client=None, seed: int = 0, batch: int = BATCH, neighbours: int | None = None,
         rounds: int | None = None, max_move: float = MAX_MOVE, progress: bool = True):
    """Plan a motion of ``task`` from ``start`` to ``goal`` over a roadmap, within ``budget`` s.

    Parameters
    ----------
    task
        An :class:`ocp.Task` (on ``model``) or anything :func:`ocp.catalog.resolve` takes: its
        model, contacts, costs, constraints, N and T are the planned motion's, and its ends unless
        ``start`` and ``goal`` (joint angles, rad) are given. Each end is projected onto the
        nearest posture that can be held still (at most ``max_move`` rad per joint).
    budget
        Seconds for the whole search (the roadmap's growth and every solve), at least one round.
    roadmap
        A folder: its roadmap is reused (it must have been built for the same robot, contacts and
        terms) and grown, and saved back after every round. None: a new roadmap, in memory.
    workers, scheduler, client
        Where edges are solved: a Dask ``client``, the scheduler at ``scheduler``, a local cluster
        of ``workers`` processes, or this process when ``workers=0``.
    seed
        The sampler's seed: the same seed on the same roadmap plans the same motion (with
        ``workers=0``; on Dask the edges of a round finish in any order, so within the budget a
        different set may be found).
    batch, neighbours, rounds
        Postures sampled per round; neighbours each joins (default: PRM*'s, growing with log n);
        rounds of sampling at most (None: until the budget is spent).

    Returns
    -------
    ocp.Result
        The cheapest validated motion found (or the last failure), with
        ``validation["planner"]``: how far the projection moved each joint of the ends
        (``start_moved``, ``goal_moved``, rad or m), the roadmap's size, every candidate solved,
        the chosen route (None: the straight line) and the best cost against time (``curve``).
        Every solve ends with the budget (``Problem.solve``'s ``time_limit``), the straight
        line's at half of it; an edge that starts before the budget ends is finished.
    """
    from ocp import catalog, fidelity
    from ocp.planner.roadmap import DaskRunner, LocalRunner, Roadmap

    t_start = time.monotonic()
    if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not math.isfinite(budget) or budget <= 0:
        raise ValueError(f"budget must be a positive number of seconds, got {budget!r}")
    deadline = t_start + float(budget)
    spec = task
    task, model = catalog.resolve(task, model=model)
    start = task.start if start is None else start
    goal = task.goal if goal is None else goal
    folder = None if roadmap is None else Path(roadmap)
    if folder is not None and (folder / "roadmap.json").is_file():
        graph = Roadmap.load(folder, task, model)
    else:
        graph = Roadmap(task, model)
    ends = _ends(graph.statics, start, goal, max_move)
    task = replace(task, start=tuple(ends[0]), goal=tuple(ends[1]))
    s, g = graph.add(ends, label="query")
    rng = np.random.default_rng(seed)

    if client is not None:
        runner_context = contextlib.nullcontext(DaskRunner(client))
    elif workers == 0 and scheduler is None:
        runner_context = contextlib.nullcontext(LocalRunner())
    else:
        runner_context = _dask_runner(scheduler, workers)
    search = _Search(t_start)
    full = _FullSolver(task, model)
    bar = _bar(budget, progress)

    def note(text: str) -> None:
        elapsed = time.monotonic() - t_start
        bar.set_postfix_str(f"{len(graph)} postures, {len(graph.found)} edges, best {search.best_text}, "
                            f"{max(0.0, budget - elapsed):.0f} s left; {text}", refresh=False)
        bar.update(min(budget, elapsed) - bar.n)

    def left() -> float:
        return deadline - time.monotonic()

    try:
        note("the straight line")  # before the cluster starts: the first candidate comes soonest
        search.consider(full.solve(None, LINE_SHARE * left()), "straight line", None)
        with runner_context as runner:
            new, tried, done, backlog = [], set(), 0, []
            while True:
                # the ends join their nearest postures again as the roadmap grows, and the edges a
                # round had no time for wait for the next; the ends' first, then the shortest
                jobs = {job[:2]: job for job in [*backlog, *graph.connections([s, g, *new], neighbours)]}
                jobs = sorted(jobs.values(), key=lambda job: (s not in job[:2] and g not in job[:2], job[4]))
                note(f"solving {len(jobs)} edges")
                graph.connect(jobs, runner, time.monotonic() + ROUND_SHARE * left(), on_edge=lambda e: note("edges"))
                backlog = [job for job in jobs if job[:2] not in graph.edges]
                if folder is not None:
                    graph.save(folder)  # after every round: another process may read it
                # the cheapest routes not solved yet, each stitched into the whole task's guess
                untried = [r for r, _ in graph.routes(s, g, ROUTES + len(tried)) if tuple(r) not in tried]
                for route in untried[:ROUTES]:
                    if time.monotonic() >= deadline:
                        break
                    tried.add(tuple(route))
                    note(f"solving route {len(tried)}")
                    search.consider(full.solve(graph.stitched(route, task), left()), "route", route)
                if time.monotonic() >= deadline or (rounds is not None and done >= rounds):
                    break
                done += 1
                q, ok = graph.statics.project(graph.statics.sample(batch, rng))
                new = graph.add(q[ok]) if ok.any() else []
    finally:
        bar.close()
        if folder is not None:  # an interrupted search keeps every edge it solved
            graph.save(folder)
    best, curve, candidates = search.best, search.curve, search.candidates
    result = best if best is not None else search.last
    result.validation["fidelity"] = fidelity.check(result, model)
    moved = ends - np.array([start, goal], dtype=float)
    result.validation["planner"] = {
        "start_moved": moved[0].tolist(), "goal_moved": moved[1].tolist(),  # rad (m for a prismatic joint)
        "postures": len(graph), "edges_tried": len(graph.edges), "edges_found": len(graph.found),
        "roadmap_build_time": graph.build_time, "budget": float(budget), "seed": seed,
        "time": time.monotonic() - t_start, "curve": curve, "candidates": candidates,
        "route": search.route, "ends": [s, g],  # the start's and goal's postures in the roadmap
        "roadmap": None if folder is None else str(folder.resolve()),
    }
    result.roadmap = graph  # in memory only, for figures
    catalog.remember(result, spec)  # a task file's Result rebuilds its robot from it
    return result


class _Search:
    """The candidates solved so far and the cheapest validated one, with the curve of its cost
    against time (s since ``t_start``)."""

    def __init__(self, t_start: float):
        self.t_start = t_start
        self.best = self.last = self.route = None
        self.curve, self.candidates = [], []

    @property
    def best_text(self) -> str:
        return "-" if self.best is None else f"{self.best.total_cost:.5g}"

    def consider(self, result, source: str, route) -> None:
        elapsed = time.monotonic() - self.t_start
        cost = result.total_cost
        self.candidates.append({"source": source, "time": elapsed, "success": result.success, "cost": cost,
                                "status": result.status if result.success else result.failure, "route": route})
        self.last = result
        if result.success and (self.best is None or cost < self.best.total_cost * (1 - IMPROVEMENT)):
            self.best, self.route = result, route
            self.curve.append({"time": elapsed, "cost": cost, "source": source})


class _FullSolver:
    """The whole task's Problem, built once, solved from the straight line or a stitched route:
    PS+D, or D for a robot with a joint without motor (whose PS phase has no solution)."""

    def __init__(self, task, model):
        from ocp.formulation import pseudo_static_default
        from ocp.problem import Problem

        self.problem = Problem(task, model)
        self.pseudo_static = pseudo_static_default(task, model)

    def solve(self, blocks, time_limit: float):
        from ocp.inputs import Guess
        from ocp.problem import MIN_WALL_TIME

        guess = Guess(blocks={k: blocks[k] for k in ("q", "v")}) if blocks is not None else None
        return self.problem.solve(guess=guess, pseudo_static=self.pseudo_static,
                                  time_limit=max(time_limit, MIN_WALL_TIME))  # once spent: stops at once


@contextlib.contextmanager
def _dask_runner(scheduler, workers):
    from ocp.explore.sweeps import dask_client
    from ocp.planner.roadmap import DaskRunner

    with dask_client(scheduler, workers) as client:
        yield DaskRunner(client)


def _bar(budget: float, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=float(budget), unit="s", desc="plan", bar_format="{desc}: {bar} {n:.0f}/{total:.0f} s {postfix}",
                file=sys.stderr, disable=not enabled)


__all__ = ["BATCH", "MAX_MOVE", "plan"]
