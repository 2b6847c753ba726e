"""matplotlib figures of the thesis's kinds, drawn from a :class:`ocp.result.Result`.

Every function takes a Result (plain arrays) and returns a matplotlib Figure; nothing here looks
at solver internals. Angles are shown in degrees, as in the thesis; the positions of prismatic
joints in metres, on an axis of their own. Any planar chain is drawn: its joints are read from
the URDF the Result carries, and :func:`figures_for` leaves out the humanoid's own figures (heel,
hand) for a robot that has no foot constraint or hand.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ocp.storage import write_atomic
from viz import failure_mark

JOINTS = ("ankle", "knee", "hip", "shoulder", "elbow")
FRAME_PERIOD = 0.71  # s between stick figures, about: Figures 4.3, 4.8, 4.13 and 4.18 cut 5 s into 7 gaps
FRAMES = 5  # gaps between stick figures at least, for a motion shorter than FRAMES * FRAME_PERIOD
# A contact point is circled in a frame when its normal force is at least BEARING (N). The smooth
# law of robot.contact never reaches zero: with the thesis's F0 = 400 N and kappa = 5e4 N/m a
# point 4.7 cm above the ground still bears 10 N (8 N at 5 cm), one at 0.8 m nothing at all.
BEARING = 10.0


def joints(result) -> tuple[list[str], list[str]]:
    """Names and kinds ("revolute" or "prismatic") of a Result's joints: the humanoid's thesis
    names, else those of the URDF it carries, else q1 ... qn (all revolute)."""
    nq = result.q.shape[1]
    model = result.model or {}
    if model.get("name", "humanoid") == "humanoid" and nq == len(JOINTS):
        return list(JOINTS), ["revolute"] * nq
    if model.get("urdf"):
        import pinocchio as pin

        from robot.urdf import check_planar_chain

        chain = check_planar_chain(pin.buildModelFromXML(model["urdf"]), f"URDF of {result.task}")
        if len(chain.joint_names) == nq:
            return list(chain.joint_names), list(chain.kinds)
    return [f"q{j + 1}" for j in range(nq)], ["revolute"] * nq


def _plot_joints(ax, t, values, names, kinds, units, **style) -> list:
    """Each joint's ``values`` (len(t), nq) against ``t``: revolute ones on ``ax`` in degrees,
    prismatic ones on a twin axis in their own unit; ``units`` are the (angle, length) labels."""
    lines, twin = [], None
    prismatic = [j for j, kind in enumerate(kinds) if kind == "prismatic"]
    if prismatic:
        twin = getattr(ax, "_getup_twin", None) or ax.twinx()
        ax._getup_twin = twin
        twin.set_ylabel(units[1])
    ax.set_ylabel(units[0])
    colors = style.pop("colors", {})
    for j, name in enumerate(names):
        kwargs = dict(style, **({"color": colors[name]} if name in colors else {}))
        if j in prismatic:
            line, = twin.plot(t, values[:, j], label=f"{name} (right)", **kwargs)
        else:
            line, = ax.plot(t, np.degrees(values[:, j]), label=name, **kwargs)
        lines.append(line)
    return lines


def _frames(result, period: float | None = None) -> tuple[np.ndarray, float]:
    """The nodes of the stick figures and their spacing (s): the motion's duration T cut into
    n equal gaps, a figure at the node nearest to each k T / n (k = 0 ... n, so the first and the
    last node are both shown and no two figures crowd at the end).

    n = round(T / period), at least 1. ``period`` defaults to :data:`FRAME_PERIOD`, and then n is
    at least :data:`FRAMES` (a motion shorter than FRAMES * FRAME_PERIOD still shows FRAMES + 1
    figures). The spacing T / n is what the figure states: 5 / 7 = 0.714 s for the thesis's 5 s.
    On a grid coarser than the spacing two k may share a node, which is shown once.
    """
    T = float(result.t[-1] - result.t[0])
    n = max(FRAMES, round(T / FRAME_PERIOD)) if period is None else max(1, round(T / period))
    times = result.t[0] + T * np.arange(n + 1) / n
    idx = np.abs(result.t[None, :] - times[:, None]).argmin(axis=1)
    return np.unique(idx), T / n


def bearing(result, nodes) -> list[list[int]]:
    """For each node of ``nodes``, the indices of the active contact points whose normal force
    there is at least :data:`BEARING` N: the points that touch the ground in that frame.

    The force is the Result's own at the node's time (:meth:`ocp.result.Result.sample`: on the
    interval grid the force of the interval that starts at the node, the last one at the end).
    A Result without active contacts (or without forces) has none."""
    active = [result.point_names.index(n) for n in result.active]
    if not active or result.forces.size == 0:
        return [[] for _ in nodes]
    fn = result.sample(result.t[np.asarray(nodes)], names=("forces",))["forces"][:, :, 1]  # (frames, P)
    return [[k for k in active if fn[j, k] >= BEARING] for j in range(len(fn))]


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


def filmstrip(result, period: float | None = None, compare=None, labels=("result", "reference")):
    """Stick figures evenly spaced over the motion, side by side (Figures 4.3 ...); with
    ``compare``, a second Result drawn behind in another colour (Figures 5.1, 5.3, 5.5, 5.7).

    The figures are about ``period`` seconds apart, exactly T / n for n = round(T / period) gaps
    (:func:`_frames`): by default the thesis's 0.71 s (0.714 s for T = 5 s), or T / 5 for a
    motion shorter than five of them. The title states the spacing. An active contact point is
    circled in the frames where it bears at least :data:`BEARING` N (:func:`bearing`). The ground
    (height 0) is drawn when the task has one."""
    frames, every = _frames(result, period)
    span = np.ptp(result.points[:, 0, :]) if result.points.size else 1.0
    spacing = max(1.6, span + 0.4)
    fig, ax = plt.subplots(figsize=(1.6 * len(frames) + 1, 3.2))
    touching = bearing(result, frames)
    ground = getattr(result.definition, "ground", True)
    for j, i in enumerate(frames):
        offset = j * spacing
        if compare is not None:
            k = int(np.argmin(np.abs(compare.t - result.t[i])))
            _stick(ax, compare.points[k], offset, "tab:red", alpha=0.45)
        _stick(ax, result.points[i], offset, "tab:blue", contacts=touching[j])
        below = -0.12 if ground else result.points[i, 1, :].min() - 0.12  # under the figure
        ax.text(offset, below, f"{result.t[i]:.2f} s", ha="center", va="top", fontsize=8)
    if ground:
        ax.axhline(0.0, color="0.3", lw=1)
    ax.set_aspect("equal")
    low = min(0.0, result.points[:, 1, :].min()) if result.points.size else 0.0
    ax.set_ylim(low - 0.25, max(low + 1.6, result.points[:, 1, :].max() + 0.1))
    ax.set_xticks([])
    ax.set_ylabel("height (m)")
    title = f"{result.task}: {every:.3g} s per frame"
    if result.active:
        title += f", ○ contact bearing ≥ {BEARING:g} N"
    if compare is not None:
        title += f" (blue: {labels[0]}, red: {labels[1]})"
    _title(ax, result, title)
    fig.tight_layout()
    return fig


def states_and_inputs(result):
    """Joint angles, velocities and torques against time (Figure 4.4); prismatic joints'
    positions (m), rates (m/s) and forces (N) on the right-hand axes."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    fine = np.linspace(result.t[0], result.t[-1], 20 * (len(result.t) - 1) + 1)
    u = result.sample(fine, names=("u",))["u"]  # as the scheme holds or ramps it between nodes
    names, kinds = joints(result)
    colors = {name: f"C{j}" for j, name in enumerate(names)}
    lines = _plot_joints(axes[0], result.t, result.q, names, kinds, ("angle (deg)", "position (m)"), colors=colors)
    _plot_joints(axes[1], result.t, result.v, names, kinds, ("velocity (deg/s)", "velocity (m/s)"), colors=colors)
    for j, name in enumerate(names):
        axes[2].plot(fine, u[:, j], label=name, color=colors[name])
    axes[2].set_ylabel("torque (N m)" if "prismatic" not in kinds else "torque (N m), force (N)")
    axes[2].set_xlabel("time (s)")
    axes[0].legend(lines, [line.get_label() for line in lines], ncol=5, fontsize=8, loc="upper center")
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
    tm = result.times("base_reaction")
    ft, fn = result.base_reaction[:, 0], result.base_reaction[:, 1]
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


def _mu(result) -> float:
    """The friction coefficient of the Result's contact model (the default one for a Result of
    schema 1, which did not keep it)."""
    from robot.contact import ContactModel

    contact = getattr(result.definition, "contact", None)
    return float((contact or ContactModel()).mu)


def contact_forces(result, point: str | None = "hand"):
    """Normal and tangential ground force on one point (Figure 4.6), or with ``point=None`` on
    every point with an active contact.

    While a point slides its friction reaches the cone, |F_t| = mu F_n: with mu = 1 the
    tangential curve lies on the normal one (or on its mirror, sliding the other way). So the
    normal force is drawn as a thick light band and the tangential one as a thin dashed line on
    top of it, and the title says what their meeting means."""
    points = list(result.active) if point is None else [point]
    tm = result.times("forces")
    mu = _mu(result)
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for c, name in enumerate(points):
        k = result.point_names.index(name)
        suffix = f" ({name})" if point is None else ""
        color = f"C{c}" if point is None else None
        ax.plot(tm, result.forces[:, k, 1], lw=6, alpha=0.35, solid_capstyle="butt",
                color=color or "tab:blue", label=f"normal $F_n${suffix}")
        ax.plot(tm, result.forces[:, k, 0], lw=1.4, ls="--", color=color or "tab:orange",
                label=f"tangential $F_t${suffix}")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("force (N)")
    _title(ax, result, f"{result.task}: ground forces on the {point or ', '.join(points)}\n"
                       f"$|F_t| < \\mu F_n$ while it holds still, $|F_t| = \\mu F_n$ while it slides ($\\mu$ = {mu:g})")
    ax.legend(fontsize=8)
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


def _has_foot(result) -> bool:
    from ocp.humanoid import foot_of

    if result.definition is None:  # a Result of schema 1: the humanoid's
        return True
    return foot_of(result.definition) is not None


def figures_for(result) -> dict:
    """The figures that mean something for ``result``, by file name: all of :data:`FIGURES` for
    the humanoid; for another robot no heel figure without a foot constraint, and the forces of
    its active contacts (``contact_forces``) instead of the hand's."""
    out = {}
    for name, make in FIGURES.items():
        if name == "heel" and not _has_foot(result):
            continue
        if name == "hand_forces" and "hand" not in result.point_names:
            if result.active:
                out["contact_forces"] = lambda r: contact_forces(r, point=None)
            continue
        out[name] = make
    return out


def write_png(fig, path: str | Path, dpi: int = 110) -> Path:
    """``fig`` as a PNG at ``path``, closed; whole or not at all: a full disk leaves the old PNG,
    not a truncated one."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    return write_atomic(Path(path), buffer.getvalue())


def write_all(result, directory: str | Path, dpi: int = 110) -> list[Path]:
    """Every figure of a Result (:func:`figures_for`) as PNG files in ``directory``; returns their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    return [write_png(make(result), directory / f"{name}.png", dpi) for name, make in figures_for(result).items()]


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
    names, kinds = joints(result)
    colors = {name: f"C{j}" for j, name in enumerate(names)}
    units = ("angle (deg): plan —, open loop --", "position (m)")
    lines = _plot_joints(ax, result.t, result.q, names, kinds, units, colors=colors)
    _plot_joints(ax, result.t, loop, names, kinds, units, colors=colors, ls="--", lw=1)
    for axis, scale, kind in ((ax, np.degrees, "revolute"), (getattr(ax, "_getup_twin", None), lambda x: x, "prismatic")):
        columns = [j for j, k in enumerate(kinds) if k == kind]
        if axis is None or not columns:
            continue
        low, high = scale(result.q[:, columns].min()), scale(result.q[:, columns].max())
        pad = 10 if kind == "revolute" else 0.1
        axis.set_ylim(low - 0.15 * (high - low) - pad, high + 0.15 * (high - low) + pad)  # the open loop may leave far
    drift = report["drift_time"]
    if drift is not None:
        ax.axvline(drift, color="0.3", lw=1, ls=":")
        ax.text(drift, ax.get_ylim()[1], f" drift at {drift:.2f} s", va="top", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.legend(lines, [line.get_label() for line in lines], ncol=5, fontsize=8, loc="upper center",
              bbox_to_anchor=(0.5, -0.18))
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
