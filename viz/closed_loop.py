"""Figures and the animation of a closed-loop run (:mod:`ocp.mpc`): plan against execution.

- :func:`tracking`: joint angles and torques of the plan, the closed loop and the open loop;
- :func:`resolve_times`: each control period's re-plan wall time;
- :func:`export_html`: the offline meshcat animation of the executed motion with the plan as a
  translucent ghost (the same page as :func:`viz.animation.export_html`, two robots).

Everything takes Results (plain arrays), as the rest of ``viz``.
"""

from __future__ import annotations

import base64
import html
import math
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ocp.storage import write_atomic
from viz import failure_mark
from viz.figures import joints, write_png

GHOST = [0.55, 0.55, 0.95, 0.35]  # RGBA of the plan's ghost


def _push_span(ax, result) -> None:
    push = result.validation.get("simulation", {}).get("push")
    if push:
        ax.axvspan(push["start"], push["start"] + push["duration"], color="tab:red", alpha=0.15, lw=0)


def tracking(plan, closed, open_loop=None, label: str = "closed loop"):
    """Joint angles (deg) and torques (N m) against time: the plan dashed, ``closed`` (the closed
    loop, or the run ``label`` names) solid,
    the open loop dotted (up to where it failed); the push shaded."""
    names, _ = joints(plan)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, name in enumerate(names):
        c = colors[j % len(colors)]
        axes[0].plot(plan.t, np.degrees(plan.q[:, j]), "--", color=c, lw=1.2)
        axes[0].plot(closed.t, np.degrees(closed.q[:, j]), "-", color=c, lw=1.6, label=name)
        axes[1].step(plan.t[:-1], plan.u[:, j], "--", where="post", color=c, lw=1.2)
        axes[1].step(closed.t[:-1], closed.u[:, j], "-", where="post", color=c, lw=1.4, label=name)
        if open_loop is not None:
            axes[0].plot(open_loop.t, np.degrees(open_loop.q[:, j]), ":", color=c, lw=1.2)
    for ax in axes:
        _push_span(ax, closed)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("joint angle (deg)")
    axes[1].set_ylabel("torque (N m)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(ncol=5, fontsize=8, loc="upper left")
    sim = closed.validation["simulation"]
    push = sim.get("push")
    what = "no push" if not push else (f"push {push['force'][0]:g}, {push['force'][1]:g} N on the {push['link']} at "
                                       f"{push['start']:g} s for {push['duration']:g} s")
    title = f"{closed.task}: plan (dashed), {label} (solid)"
    if open_loop is not None:
        fail = open_loop.validation["simulation"]["failure"]
        title += ", open loop (dotted" + (f", fails at {fail['time']:.2f} s)" if fail else ")")
    mark = failure_mark(closed)
    axes[0].set_title(f"{mark + chr(10) if mark else ''}{title}\n{what}", color="tab:red" if mark else "black",
                      fontsize=10)
    fig.tight_layout()
    return fig


def resolve_times(closed):
    """The wall time (ms) of each period's re-plan, with its median and the period."""
    mpc = closed.validation["mpc"]
    periods = mpc["periods"]
    t = np.array([p["time"] for p in periods])
    ms = 1000 * np.array([p["solve_time"] for p in periods])
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.plot(t, ms, ".-", lw=0.8, ms=3, label="re-plan wall time")
    ax.axhline(1000 * mpc["period"], color="k", ls="--", lw=1, label=f"control period ({1000 * mpc['period']:.0f} ms)")
    ax.axhline(np.median(ms), color="tab:green", lw=1, label=f"median ({np.median(ms):.0f} ms)")
    _push_span(ax, closed)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ms")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    how = ("Ipopt" if mpc.get("mode", "ipopt") == "ipopt" else
           f"RTI, one SQP step, {mpc.get('hessian', 'exact')} Hessian, {mpc.get('qpsol')}")
    ax.set_title(f"{closed.task}: re-plan per period ({how}, horizon {mpc['horizon']} intervals)\n"
                 f"p50 {1000 * mpc['p50']:.0f}, p95 {1000 * mpc['p95']:.0f}, max {1000 * mpc['max']:.0f} ms",
                 fontsize=10)
    fig.tight_layout()
    return fig


def write_figures(plan, closed, open_loop, directory) -> list[Path]:
    """``tracking.png`` and ``resolve_times.png`` into ``directory``."""
    return [write_png(fig, Path(directory) / f"{name}.png")
            for name, fig in (("tracking", tracking(plan, closed, open_loop)), ("resolve_times", resolve_times(closed)))]


def _foot_motion(result, times):
    """The executed foot's pose (x, lift, tilt) at ``times`` and its sole, or None without one."""
    if "foot" not in result.series or result.definition is None:
        return None
    from ocp.humanoid.tasks import foot_of

    sole = foot_of(result.definition)
    if sole is None:
        return None
    pose = np.column_stack([np.interp(times, result.t, result.series["foot"][:, j]) for j in range(3)])
    return {"pose": pose, "length": sole.a01 + sole.a02, "centre": (sole.a02 - sole.a01) / 2}


def _draw(vis, result, ghost, fps: int) -> None:
    """The executed motion and, translucent, the plan (held at its end) on meshcat ``vis``."""
    import meshcat.geometry as g
    import meshcat.transformations as tf
    import pinocchio as pin
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    from viz.animation import ROOT, _urdf_text, side_view

    with tempfile.TemporaryDirectory(prefix="getup-urdf-") as tmp:
        urdf = Path(tmp, "robot.urdf")
        urdf.write_text(_urdf_text(result))
        model, _, visual = pin.buildModelsFromUrdf(str(urdf), geometry_types=[pin.GeometryType.COLLISION,
                                                                               pin.GeometryType.VISUAL])
    vis[ROOT].set_transform(tf.rotation_matrix(math.pi / 2, [1, 0, 0]))
    robots = {}
    for name, color in (("humanoid", None), ("plan", GHOST)):
        viz = MeshcatVisualizer(model, visual, visual)
        viz.initViewer(viewer=vis, loadModel=False)
        viz.loadViewerModel(rootNodeName=f"{ROOT}/{name}", visual_color=color)
        robots[name] = viz
    if getattr(result.definition, "ground", True):
        vis[f"{ROOT}/ground"].set_object(g.Box([8.0, 0.02, 1.0]), g.MeshLambertMaterial(color=0x888888, opacity=0.6))
        vis[f"{ROOT}/ground"].set_transform(tf.translation_matrix([0.0, -0.011, 0.0]))
    times = np.arange(0.0, result.t[-1] + 1e-9, 1.0 / fps)
    motions = {"humanoid": result.sample(np.clip(times, 0, result.t[-1]), names=("q",))["q"],
               "plan": ghost.sample(np.clip(times, 0, ghost.t[-1]), names=("q",))["q"]}
    foot = _foot_motion(result, times)
    if foot is not None:  # an engine's free foot (MuJoCo): the executed robot stands on it
        vis[f"{ROOT}/humanoid/foot"].set_object(g.Box([foot["length"], 0.03, 0.1]),
                                                 g.MeshLambertMaterial(color=0x444444))
        vis[f"{ROOT}/humanoid/foot"].set_transform(tf.translation_matrix([foot["centre"], -0.015, 0.0]))
    data, vdata = model.createData(), visual.createData()
    anim = Animation(default_framerate=fps)
    for i in range(len(times)):
        with anim.at_frame(vis, i) as frame:
            if foot is not None:
                x, y, tilt = foot["pose"][i]
                frame[f"{ROOT}/humanoid"].set_transform(tf.translation_matrix([x, y, 0.0])
                                                        @ tf.rotation_matrix(tilt, [0, 0, 1]))
            for name, viz in robots.items():
                pin.forwardKinematics(model, data, motions[name][i])
                pin.updateGeometryPlacements(model, data, visual, vdata)
                for obj, placement in zip(visual.geometryObjects, vdata.oMg):
                    frame[viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)].set_transform(placement.homogeneous)
    vis.set_animation(anim, play=True, repetitions=1000)
    side_view(vis, result)


def export_html(result, plan, path, fps: int = 30) -> Path:
    """The offline page of ``result`` (a simulated run) with ``plan`` as a ghost."""
    import meshcat

    from viz.animation import _PAGE, _Recorder

    recorder = _Recorder()
    vis = meshcat.Visualizer(window=recorder)
    _draw(vis, result, plan, fps)
    viewer_js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    commands = ",\n".join(f'"{base64.b64encode(c).decode()}"' for c in recorder.commands)
    title = f"getup: {result.task}, executed (solid) and planned (ghost)"
    mark = failure_mark(result)
    banner = f'<div id="failed">{html.escape(mark)}</div>\n' if mark else ""
    page = _PAGE.format(title=html.escape(f"{mark} {title}" if mark else title), banner=banner, viewer=viewer_js,
                        commands=commands)
    return write_atomic(Path(path), page)


__all__ = ["export_html", "resolve_times", "tracking", "write_figures"]
