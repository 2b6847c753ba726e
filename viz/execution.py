"""Figures of a plan executed on a plant (:mod:`ocp.engines`): what MuJoCo's foot and contacts did.

- :func:`foot`: the foot's tilt, slip and lift, and its centre of pressure against the sole's
  ends and the plan's (u_1 / F_n of the removed foot, §3.6);
- :func:`contact_forces`: the ground's forces at the plan's contacts and on the sole, executed
  against planned;
- :func:`write_execution`: those two, the tracking figure and the animation with the plan as a
  ghost, for the runs of ``getup execute``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from viz import failure_mark
from viz.closed_loop import _push_span, export_html, tracking
from viz.figures import write_png


def _planned_cop(plan) -> np.ndarray:
    """The plan's centre of pressure along the sole from the ankle, m: u_1 / F_n on each interval."""
    fn = plan.base_reaction[:, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(fn > 1e-9, plan.u[:, 0] / fn, np.nan)


def _foot(plan):
    from ocp.humanoid.tasks import FootConstraint

    return next((t for t in plan.definition.constraints if isinstance(t, FootConstraint)), None)


def foot(plan, executed):
    """Foot tilt (deg), slip and lift (mm), and the centre of pressure (m) against time."""
    pose = executed.series["foot"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(executed.t, np.degrees(pose[:, 2]), color="tab:purple", label="tilt")
    limit = np.degrees(executed.validation["engine"]["tilt_tol"])
    axes[0].axhspan(-limit, limit, color="tab:green", alpha=0.12, lw=0, label=f"±{limit:g}° (flat)")
    axes[0].set_ylabel("foot tilt (deg)")
    axes[1].plot(executed.t, 1000 * pose[:, 0], label="slip (x)")
    axes[1].plot(executed.t, 1000 * pose[:, 1], label="lift (y)")
    axes[1].set_ylabel("foot (mm)")
    term = _foot(plan)
    t_int = executed.t[:-1]
    if "centre_of_pressure" in executed.series and term is not None:
        f = term.foot
        axes[2].axhspan(-f.a01, f.a02, color="0.85", lw=0, label="sole")
        if term.margin:
            axes[2].axhspan(-f.a01 + term.margin, f.a02 - term.margin, color="0.7", lw=0, label="planned within")
        axes[2].plot(t_int, executed.series["centre_of_pressure"][:, 0], color="tab:red", lw=1.2, label="executed")
        axes[2].step(plan.t[:-1], _planned_cop(plan), "--", where="post", color="k", lw=1.0, label="planned")
        axes[2].set_ylim(-1.3 * f.a01, 1.6 * f.a02)
    axes[2].set_ylabel("centre of pressure (m)\ntoe < 0 < heel")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        _push_span(ax, executed)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncol=4)
    mark = failure_mark(executed)
    axes[0].set_title(f"{mark + chr(10) if mark else ''}{executed.task}: the foot in "
                      f"{executed.validation['engine']['name']}", color="tab:red" if mark else "black", fontsize=10)
    fig.tight_layout()
    return fig


def contact_forces(plan, executed):
    """Normal and tangential ground forces (N) at each of the plan's contacts and on the sole:
    executed solid, planned dashed."""
    names = [n for n in plan.point_names if n in plan.active] + [plan.point_names[0]]
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.2 * len(names) + 0.6), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        k = plan.point_names.index(name)
        base = name == plan.point_names[0]
        planned = plan.base_reaction if base else plan.forces[:, k]
        done = executed.base_reaction if base else executed.forces[:, k]
        for col, (label, color) in enumerate((("tangential", "tab:orange"), ("normal", "tab:blue"))):
            ax.step(plan.t[:-1], planned[:, col], "--", where="post", color=color, lw=1.1)
            ax.plot(executed.t[:-1], done[:, col], "-", color=color, lw=1.0, alpha=0.8, label=label)
        ax.set_ylabel(f"{'sole (ankle)' if base else name} (N)")
        _push_span(ax, executed)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncol=2)
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(f"{executed.task}: ground forces, {executed.validation['engine']['name']} (solid) and "
                         "the plan's contact law (dashed)", fontsize=10)
    fig.tight_layout()
    return fig


def write_engine_figures(plan, executed, directory) -> list[Path]:
    """foot.png and contact_forces.png of ``executed`` (a run on MuJoCo) into ``directory``."""
    directory = Path(directory)
    return [write_png(foot(plan, executed), directory / "foot.png"),
            write_png(contact_forces(plan, executed), directory / "contact_forces.png")]


def write_execution(plan, runs: dict, directory) -> list[Path]:
    """The figures and animation of ``getup execute``'s ``runs`` ({controller: Result}): the feedback
    run's (else the only one's) foot, forces and animation, every run in the tracking figure."""
    directory = Path(directory)
    main = runs.get("feedback") or next(iter(runs.values()))
    paths = [write_png(tracking(plan, main, runs.get("open_loop") if main is not runs.get("open_loop") else None,
                           label="feedback" if "feedback" in runs else "open loop"), directory / "tracking.png")]
    if "engine" in main.validation:
        paths += write_engine_figures(plan, main, directory)
    paths.append(export_html(main, plan, directory / "animation.html"))
    return paths


__all__ = ["contact_forces", "foot", "write_engine_figures", "write_execution"]
