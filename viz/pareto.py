"""Figures of many Results: a Pareto front with stick-figure insets, and a catalogue of optima.

Both take plain data (objective values, Results); nothing here looks at solver internals.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from viz.figures import _frames, _stick, bearing


def _strip(ax, result, idx, spacing: float, lw: float) -> None:
    """The postures at nodes ``idx`` side by side, ``spacing`` m apart, the contacts that bear
    weight circled (:func:`viz.figures.bearing`)."""
    for j, (i, touching) in enumerate(zip(idx, bearing(result, idx))):
        _stick(ax, result.points[i], j * spacing, "tab:blue", contacts=touching)
    ax.axhline(0.0, color="0.3", lw=lw)
    ax.set_aspect("equal")
    ax.set_xticks([])


def _poses(ax, result, frames: int = 5) -> None:
    """A motion in one small axes: ``frames`` postures side by side, the bearing contacts circled."""
    idx = np.linspace(0, len(result.t) - 1, frames).round().astype(int)
    _strip(ax, result, idx, max(1.2, np.ptp(result.points[:, 0, :]) + 0.2), lw=0.8)
    ax.set_yticks([])


def front(f, methods, on_front, supported=None, labels=("f_a", "f_b"), insets=None, title=""):
    """The Pareto front: weighted-sum runs (circles), epsilon-constraint runs (crosses), the
    non-dominated ones joined, and those off the weighted sums' convex hull ringed in red.

    Parameters
    ----------
    f
        (n, 2) objective values of the converged runs.
    methods
        (n,) "weighted" or "epsilon".
    on_front, supported
        (n,) booleans: non-dominated; on the lower convex hull (None: not drawn).
    labels
        Axis labels.
    insets
        {point index: Result}: small filmstrips of chosen points, linked to them.
    """
    f = np.asarray(f, dtype=float)
    methods = np.asarray(methods)
    on_front = np.asarray(on_front, dtype=bool)
    fig, ax = plt.subplots(figsize=(9, 6.5))
    ws, ec = methods == "weighted", methods == "epsilon"
    ax.plot(f[ws, 0], f[ws, 1], "o", color="tab:blue", mfc="none", ms=8, label="weighted sums")
    ax.plot(f[ec, 0], f[ec, 1], "x", color="tab:orange", ms=8, mew=2, label="epsilon constraint")
    order = np.flatnonzero(on_front)[np.argsort(f[on_front, 0])]
    ax.plot(f[order, 0], f[order, 1], "-", color="0.5", lw=1, label="non-dominated front")
    if supported is not None:
        supported = np.asarray(supported, dtype=bool)
        hull = np.flatnonzero(on_front & supported)
        hull = hull[np.argsort(f[hull, 0])]
        ax.plot(f[hull, 0], f[hull, 1], "--", color="tab:blue", lw=1, alpha=0.6, label="convex hull (weighted sums)")
        off = on_front & ~supported
        if off.any():
            ax.plot(f[off, 0], f[off, 1], "o", ms=14, mfc="none", mec="tab:red", mew=1.5,
                    label="off the hull: no weighted sum reaches it")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    spots = [(0.38, 0.62), (0.6, 0.36), (0.08, 0.08), (0.38, 0.08)]
    for (k, result), (x0, y0) in zip((insets or {}).items(), spots):
        inset = ax.inset_axes([x0, y0, 0.34, 0.14])
        _poses(inset, result)
        inset.set_title(f"({f[k, 0]:.0f}, {f[k, 1]:.0f})", fontsize=7)
        ax.annotate("", xy=(f[k, 0], f[k, 1]), xytext=(x0 + 0.17, y0 + 0.07), textcoords="axes fraction",
                    arrowprops={"arrowstyle": "-", "color": "0.4", "lw": 0.8})
    fig.tight_layout()
    return fig


def optima(results, labels=None, period: float | None = None):
    """Distinct optima side by side: one row of stick figures per Result, spaced as the filmstrip's
    (:func:`viz.figures._frames`: about ``period`` s apart, by default 0.71 s), the contacts that
    bear weight circled."""
    results = list(results)
    labels = labels or [f"optimum {k + 1}" for k in range(len(results))]
    frames = [_frames(r, period)[0] for r in results]
    width = max(len(fr) for fr in frames)
    fig, axes = plt.subplots(len(results), 1, figsize=(1.4 * width + 1, 2.2 * len(results)), squeeze=False)
    for ax, result, fr, label in zip(axes[:, 0], results, frames, labels):
        _strip(ax, result, fr, max(1.6, np.ptp(result.points[:, 0, :]) + 0.4), lw=1)
        ax.set_ylim(-0.2, max(1.6, result.points[:, 1, :].max() + 0.1))
        ax.set_title(label, fontsize=9, loc="left")
    fig.tight_layout()
    return fig


__all__ = ["front", "optima"]
