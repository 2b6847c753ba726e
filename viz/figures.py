"""matplotlib figures of the thesis's kinds, drawn from a :class:`ocp.result.Result`.

Every function takes a Result (plain arrays) and returns a matplotlib Figure; nothing here looks
at solver internals. Angles are shown in degrees, as in the thesis.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ocp.storage import write_atomic
from viz import failure_mark

JOINTS = ("ankle", "knee", "hip", "shoulder", "elbow")
FRAME_PERIOD = 0.71  # s between stick figures, as in Figures 4.3, 4.8, 4.13 and 4.18


def _frames(result, period: float) -> np.ndarray:
    """Node indices nearest to 0, period, 2 period, ... and always the last node."""
    times = np.arange(0.0, result.t[-1] + 1e-9, period)
    idx = np.abs(result.t[None, :] - times[:, None]).argmin(axis=1)
    return np.unique(np.append(idx, len(result.t) - 1))


def _title(ax, result, text: str) -> None:
    """The axes title; a failed solve says so first, in red, on a line of its own (so that a
    narrow figure does not cut it off)."""
    mark = failure_mark(result)
    if mark:
        ax.set_title(f"{mark}\n{text}", color="tab:red")
    else:
        ax.set_title(text)


def _stick(ax, points: np.ndarray, offset: float, color: str, alpha: float = 1.0, contacts=()) -> None:
    """One stick figure: points (2, P) shifted by ``offset`` along x."""
    x, y = points[0] + offset, points[1]
    ax.plot(x, y, "-", color=color, lw=2.2, alpha=alpha, solid_capstyle="round")
    ax.plot(x, y, "o", color=color, ms=3, alpha=alpha)
    for k in contacts:
        ax.plot(x[k], y[k], "o", ms=6, mfc="none", mec="k", alpha=alpha)


def filmstrip(result, period: float = FRAME_PERIOD, compare=None, labels=("result", "reference")):
    """Stick figures every ``period`` seconds side by side (Figures 4.3 ...); with ``compare``,
    a second Result drawn behind in another colour (Figures 5.1, 5.3, 5.5, 5.7)."""
    frames = _frames(result, period)
    span = np.ptp(result.points[:, 0, :]) if result.points.size else 1.0
    spacing = max(1.6, span + 0.4)
    fig, ax = plt.subplots(figsize=(1.6 * len(frames) + 1, 3.2))
    active = [result.point_names.index(n) for n in result.active]
    for j, i in enumerate(frames):
        offset = j * spacing
        if compare is not None:
            k = int(np.argmin(np.abs(compare.t - result.t[i])))
            _stick(ax, compare.points[k], offset, "tab:red", alpha=0.45)
        _stick(ax, result.points[i], offset, "tab:blue", contacts=active)
        ax.text(offset, -0.12, f"{result.t[i]:.2f} s", ha="center", va="top", fontsize=8)
    ax.axhline(0.0, color="0.3", lw=1)
    ax.set_aspect("equal")
    ax.set_ylim(-0.25, max(1.6, result.points[:, 1, :].max() + 0.1))
    ax.set_xticks([])
    ax.set_ylabel("height (m)")
    title = f"{result.task}: {period:g} s per frame"
    if compare is not None:
        title += f" (blue: {labels[0]}, red: {labels[1]})"
    _title(ax, result, title)
    fig.tight_layout()
    return fig


def states_and_inputs(result):
    """Joint angles, velocities and torques against time (Figure 4.4)."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    fine = np.linspace(result.t[0], result.t[-1], 20 * (len(result.t) - 1) + 1)
    u = result.sample(fine, names=("u",))["u"]  # as the scheme holds or ramps it between nodes
    names = JOINTS[: result.q.shape[1]] if result.q.shape[1] <= len(JOINTS) else [f"q{j + 1}" for j in range(result.q.shape[1])]
    for j, name in enumerate(names):
        axes[0].plot(result.t, np.degrees(result.q[:, j]), label=name)
        axes[1].plot(result.t, np.degrees(result.v[:, j]), label=name)
        axes[2].plot(fine, u[:, j], label=name)
    axes[0].set_ylabel("angle (deg)")
    axes[1].set_ylabel("velocity (deg/s)")
    axes[2].set_ylabel("torque (N m)")
    axes[2].set_xlabel("time (s)")
    axes[0].legend(ncol=5, fontsize=8, loc="upper center")
    _title(axes[0], result, f"{result.task}: states and inputs")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def heel_constraints(result):
    """Normal force, |F_t / F_n| against mu, centre of pressure within [-a01, a02] (Figure 4.5)."""
    from ocp.humanoid import foot_of
    from robot.foot import Foot

    foot = foot_of(result.definition) if result.definition is not None else None
    foot = foot or Foot(**(result.options.get("foot") or {}))  # a Result of schema 1 kept it there
    a01, a02, mu = foot.a01, foot.a02, foot.mu
    tm = result.times("hinge")
    ft, fn = result.hinge[:, 0], result.hinge[:, 1]
    cop = result.u[:, 0] / np.where(np.abs(fn) > 1e-9, fn, np.nan)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(tm, fn)
    axes[0].axhline(0, color="r", ls="--", lw=1)
    axes[0].set_ylabel("$F_n$ (N)")
    axes[1].plot(tm, np.abs(ft) / np.abs(fn))
    axes[1].axhline(mu, color="r", ls="--", lw=1)
    axes[1].set_ylabel("$|F_t / F_n|$")
    axes[2].plot(tm, cop)
    axes[2].axhline(-a01, color="r", ls="--", lw=1)
    axes[2].axhline(a02, color="r", ls="--", lw=1)
    axes[2].set_ylabel("centre of pressure (m)")
    axes[2].set_xlabel("time (s)")
    _title(axes[0], result, f"{result.task}: heel constraint parameters")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def contact_forces(result, point: str = "hand"):
    """Normal and tangential ground force on one point (Figure 4.6)."""
    k = result.point_names.index(point)
    tm = result.times("forces")
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(tm, result.forces[:, k, 1], label="normal")
    ax.plot(tm, result.forces[:, k, 0], label="tangential")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("force (N)")
    _title(ax, result, f"{result.task}: ground forces on the {point}")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def cost_shares(result):
    """Share of each cost term in the total (Figure 4.7)."""
    names, values = list(result.costs), np.array(list(result.costs.values()))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.bar(names, 100 * values / values.sum(), color=["tab:blue", "tab:orange", "tab:green", "tab:red"][: len(names)])
    ax.set_ylabel("share of total cost (%)")
    _title(ax, result, f"{result.task}: cost terms (total {values.sum():.4g})")
    fig.tight_layout()
    return fig


FIGURES = {
    "filmstrip": filmstrip,
    "states_inputs": states_and_inputs,
    "heel": heel_constraints,
    "hand_forces": contact_forces,
    "costs": cost_shares,
}


def write_all(result, directory: str | Path, dpi: int = 110) -> list[Path]:
    """Every figure of a Result as PNG files in ``directory``; returns their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in FIGURES.items():
        fig = make(result)
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=dpi)
        plt.close(fig)
        # Whole or not at all: a full disk leaves the old PNG, not a truncated one.
        paths.append(write_atomic(directory / f"{name}.png", buffer.getvalue()))
    return paths


def fidelity(result, report=None, model=None):
    """How far the model's own dynamics are from the plan (:func:`ocp.fidelity.check`): each
    interval re-integrated from its start node (angle and velocity errors at its end, log scale)
    and the whole horizon open loop against the plan. ``report`` is computed when None (with
    ``model`` for a robot other than the humanoid); non-finite errors (failed integrations) are
    marked at the top of their axes."""
    if report is None:
        from ocp.fidelity import check

        report = check(result, model=model)
    tm = (result.t[1:] + result.t[:-1]) / 2  # one error per interval
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    rows = ((axes[0], np.asarray(report["angle_errors"], dtype=float), "angle error (rad)"),
            (axes[1], np.asarray(report["velocity_errors"], dtype=float), "velocity error (rad/s)"))
    for ax, errors, label in rows:
        finite = np.isfinite(errors) & (errors > 0)
        ax.semilogy(tm[finite], errors[finite], ".-", color="tab:blue", ms=4, lw=1)
        top = errors[finite].max() * 3 if finite.any() else 1.0
        failed = ~np.isfinite(errors)
        if failed.any():
            ax.plot(tm[failed], np.full(failed.sum(), top), "x", color="tab:red", label="integration failed")
            ax.legend(fontsize=8, loc="lower right")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    w = report["worst_interval"]
    axes[0].axvline(tm[w["index"]], color="tab:red", lw=0.8, alpha=0.6)

    ax = axes[2]
    nq = result.q.shape[1]
    loop = report.get("open_loop_q")  # None when the report was made without the open loop
    loop = np.full((len(result.t), nq), np.nan) if loop is None else \
        np.asarray([[np.nan if x is None else x for x in row] for row in loop], dtype=float)
    names = JOINTS[:nq] if nq <= len(JOINTS) else [f"q{j + 1}" for j in range(nq)]
    for j, name in enumerate(names):
        line, = ax.plot(result.t, np.degrees(result.q[:, j]), label=name)
        ax.plot(result.t, np.degrees(loop[:, j]), "--", color=line.get_color(), lw=1)
    low, high = np.degrees(result.q.min()), np.degrees(result.q.max())
    ax.set_ylim(low - 0.15 * (high - low) - 10, high + 0.15 * (high - low) + 10)  # the open loop may leave far
    drift = report["drift_time"]
    if drift is not None:
        ax.axvline(drift, color="0.3", lw=1, ls=":")
        ax.text(drift, ax.get_ylim()[1], f" drift at {drift:.2f} s", va="top", fontsize=8)
    ax.set_ylabel("angle (deg): plan —, open loop --")
    ax.set_xlabel("time (s)")
    ax.legend(ncol=5, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    ax.grid(alpha=0.3)
    worst = report["max_angle_error"]
    largest = "inf (integration failed)" if not np.isfinite(worst) else f"{1000 * worst:.3g} mrad"
    _title(axes[0], result, f"{result.task}: the model re-integrated on each interval\n"
                            f"largest angle error {largest} (interval {w['index']} at {w['time']:.2f} s)")
    fig.tight_layout()
    return fig


def fidelity_of(result):
    """The fidelity figure from the report the Result carries (computed for a humanoid Result
    that has none; a robot solved with ``fidelity=False`` gets a figure that says so)."""
    report = result.validation.get("fidelity")
    if report is None and (result.model or {}).get("name", "humanoid") != "humanoid":
        fig, ax = plt.subplots(figsize=(8, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, f"{result.task}: no fidelity report (solved with fidelity=False)", ha="center")
        return fig
    return fidelity(result, report)


FIGURES["fidelity"] = fidelity_of
