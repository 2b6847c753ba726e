"""The planner's figures (:mod:`ocp.planner`): its roadmap with the chosen route, and the best cost
against time."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from viz.figures import _title, write_png

FIGURE_SCALE = 0.12  # a posture's stick figure, as a share of the layout's width


def layout(features: np.ndarray) -> np.ndarray:
    """2-D positions (n, 2) of postures from their point features: the first two principal
    components, so that postures far apart in the metric are far apart in the figure."""
    centred = features - features.mean(axis=0)
    if len(features) < 3:
        return np.column_stack([np.arange(len(features), dtype=float), np.zeros(len(features))])
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return centred @ vt[:2].T


def roadmap_figure(result, roadmap):
    """Every posture of ``roadmap`` as a small stick figure at its place in :func:`layout`, the
    edges found as grey lines, the route of ``result`` (its ``validation["planner"]``) and the
    query's start and goal in red."""
    from ocp.planner.roadmap import features

    info = result.validation.get("planner", {})
    route = info.get("route") or []
    ends = info.get("ends") or route[::max(len(route) - 1, 1)]  # the route's ends in older Results
    xy = layout(features(roadmap.model, roadmap.q))
    width = max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]), 1e-9)
    fig, ax = plt.subplots(figsize=(9, 7))
    for e in roadmap.found:
        ax.plot(*xy[[e.i, e.j]].T, "-", color="0.85", lw=0.6, zorder=1)
    for a, b in zip(route, route[1:]):
        ax.annotate("", xy[b], xy[a], arrowprops={"arrowstyle": "-|>", "color": "tab:red", "lw": 2}, zorder=3)
    points = [np.array(roadmap.model.points(q)) for q in roadmap.q]
    size = max(np.ptp(p, axis=1).max() for p in points) or 1.0
    for k, (p, (x, y)) in enumerate(zip(points, xy)):
        label = roadmap.labels[k]
        color = "tab:red" if k in route or k in ends else ("tab:blue" if label == "query" else "0.35")
        s = FIGURE_SCALE * width / size
        ax.plot(x + s * p[0], y + s * p[1], "-", color=color, lw=1.4, zorder=4, solid_capstyle="round")
        ax.plot(x + s * p[0, 0], y + s * p[1, 0], "s", color=color, ms=2.5, zorder=4)  # the base
    for k, text in zip(ends, ("start", "goal")):
        ax.annotate(text, xy[k], textcoords="offset points", xytext=(0, -14), ha="center", color="tab:red")
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel("first principal component of the points' positions")
    ax.set_ylabel("second")
    _title(ax, result, f"{result.task}: roadmap of {len(roadmap)} postures held still, {len(roadmap.found)} "
                       f"edges;\nroute {'-'.join(map(str, route)) if route else 'none (the straight line won)'}")
    fig.tight_layout()
    return fig


def best_cost(result):
    """Each candidate solved (its cost against the time it finished) and the best validated one
    so far as a step line."""
    info = result.validation.get("planner", {})
    fig, ax = plt.subplots(figsize=(7, 4))
    curve = info.get("curve") or []
    if curve:
        t = [c["time"] for c in curve] + [info["time"]]
        ax.step(t, [c["cost"] for c in curve] + [curve[-1]["cost"]], where="post", color="k", label="best so far")
    for source, marker in (("straight line", "s"), ("route", "o")):
        for ok, color in ((True, "tab:green"), (False, "tab:red")):
            c = [x for x in info.get("candidates", []) if x["source"] == source and x["success"] == ok]
            if c:
                ax.plot([x["time"] for x in c], [x["cost"] for x in c], marker, color=color, mfc="none",
                        label=f"{source} ({'validated' if ok else 'failed'})")
    ax.set_xlabel("time since the start of the search, s")
    ax.set_ylabel("cost")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    _title(ax, result, f"{result.task}: best cost against time (budget {info.get('budget', 0):g} s)")
    fig.tight_layout()
    return fig


def write_plan_figures(result, roadmap, directory) -> list[Path]:
    """``roadmap.png`` and ``best_cost.png`` of a planned ``result`` and its ``roadmap`` in ``directory``."""
    directory = Path(directory)
    return [write_png(roadmap_figure(result, roadmap), directory / "roadmap.png"),
            write_png(best_cost(result), directory / "best_cost.png")]


__all__ = ["best_cost", "layout", "roadmap_figure", "write_plan_figures"]
