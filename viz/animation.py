"""meshcat animations of a Result: live in a browser, or as one self-contained offline HTML page.

The robot is drawn by Pinocchio's ``MeshcatVisualizer`` from the visuals of the URDF the Result
carries (any planar chain: that URDF moves in the x-y plane, see :func:`robot.urdf.in_plane_frame`),
with the ground when the task has one and one arrow per active contact whose length follows the
contact force; the camera frames the humanoid as the thesis does, any other robot by its points. Both outputs
carry the same meshcat animation (real time, looping): :func:`show` sends it to a meshcat server,
:func:`export_html` records the same commands and embeds them, with meshcat's viewer, in a page.
"""

from __future__ import annotations

import base64
import math
import tempfile
from pathlib import Path

import numpy as np

FPS = 30
FORCE_SCALE = 1.0 / 1000.0  # m of arrow per N
ROOT = "world"


class _Recorder:
    """Stands in for a meshcat window: keeps the commands instead of sending them to a server."""

    def __init__(self):
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))

    def close(self) -> None:
        pass


def _urdf_text(result) -> str:
    """The robot's URDF as the Result carries it (older Results named the humanoid's file)."""
    from robot.urdf import HUMANOID_URDF

    text = (result.model or {}).get("urdf")
    if text:
        return text
    path = result.options.get("urdf")
    if path and Path(path).is_file():
        return Path(path).read_text()
    if result.point_names == ("ankle", "knee", "hip", "shoulder", "elbow", "hand"):
        return HUMANOID_URDF.read_text()
    raise ValueError(f"the Result of {result.task} carries no URDF to draw its robot with")


def _package_dirs() -> list[str]:
    """Where ``package://`` meshes are looked for: ROS_PACKAGE_PATH, then the share folder of the
    pip-installed robotpkg/cmeel packages (example-robot-data's robots are there)."""
    import os
    from importlib import metadata

    dirs = [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    try:
        share = Path(str(metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")))
    except metadata.PackageNotFoundError:
        share = None
    if share is not None and share.is_dir():
        dirs.append(str(share))
    return dirs


def _resample(result, fps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint angles at ``fps`` frames per second, and the contact forces and points there, by
    the transcription's own interpolation."""
    times = np.arange(0.0, result.t[-1] + 1e-9, 1.0 / fps)
    frames = result.sample(np.clip(times, 0.0, result.t[-1]), names=("q", "forces", "points"))
    # (frames, P, 2) and (frames, 2, P) -> (P, 2, frames)
    return frames["q"], frames["forces"].transpose(1, 2, 0), frames["points"].transpose(2, 1, 0)


def _arrow(point: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, float]:
    """Transform of a unit cylinder (along y) drawn from ``point`` along ``force``, and its length."""
    length = max(float(np.hypot(*force)) * FORCE_SCALE, 1e-4)
    angle = math.atan2(-force[0], force[1])  # rotates +y onto the force direction
    c, s = math.cos(angle), math.sin(angle)
    direction = np.array([-s, c])
    centre = point + direction * length / 2
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = centre
    return T, length


def _framing(result) -> tuple[np.ndarray, float]:
    """Camera target (plane coordinates, m) and distance (m): the humanoid's fixed framing, any
    other robot's box around every point it passes through."""
    if (result.model or {}).get("name", "humanoid") == "humanoid" or not result.points.size:
        return np.array([0.0, 0.6]), 2.4
    low, high = result.points.min(axis=(0, 2)), result.points.max(axis=(0, 2))
    return (low + high) / 2, max(2.4, 1.4 * float(np.max(high - low)))


def _draw(vis, result, fps: int) -> None:
    """Scene and animation of ``result`` on meshcat visualizer ``vis``."""
    import meshcat.geometry as g
    import meshcat.transformations as tf
    import pinocchio as pin
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    kinds = [pin.GeometryType.COLLISION, pin.GeometryType.VISUAL]
    with tempfile.TemporaryDirectory(prefix="getup-urdf-") as tmp:
        urdf = Path(tmp, "robot.urdf")
        urdf.write_text(_urdf_text(result))
        dirs = _package_dirs()
        try:
            model, _, visual_model = pin.buildModelsFromUrdf(str(urdf), package_dirs=dirs, geometry_types=kinds)
        except ValueError as err:  # a mesh of a package we do not know
            raise ValueError(f"cannot draw the robot of {result.task}: {err} (looked in {dirs}; add the folder "
                             "that holds its package to ROS_PACKAGE_PATH)") from None
    if model.nq != result.q.shape[1]:
        raise ValueError(f"the Result's URDF has {model.nq} joints but its motion {result.q.shape[1]}")
    # The robot moves in the x-y plane with y up; meshcat's world has z up.
    vis[ROOT].set_transform(tf.rotation_matrix(math.pi / 2, [1, 0, 0]))
    viz = MeshcatVisualizer(model, visual_model, visual_model)
    viz.initViewer(viewer=vis, loadModel=False)
    viz.loadViewerModel(rootNodeName=f"{ROOT}/humanoid")
    if getattr(result.definition, "ground", True):
        vis[f"{ROOT}/ground"].set_object(g.Box([8.0, 0.02, 1.0]), g.MeshLambertMaterial(color=0x888888, opacity=0.6))
        vis[f"{ROOT}/ground"].set_transform(tf.translation_matrix([0.0, -0.011, 0.0]))
    active = [result.point_names.index(n) for n in result.active]
    for k in active:
        vis[f"{ROOT}/forces/{result.point_names[k]}"].set_object(
            g.Cylinder(1.0, 0.012), g.MeshLambertMaterial(color=0xCC2222))

    data, visual_data = model.createData(), visual_model.createData()
    q, forces, points = _resample(result, fps)
    anim = Animation(default_framerate=fps)
    for i in range(q.shape[0]):
        pin.forwardKinematics(model, data, q[i])
        pin.updateGeometryPlacements(model, data, visual_model, visual_data)
        with anim.at_frame(vis, i) as frame:
            for obj, placement in zip(visual_model.geometryObjects, visual_data.oMg):
                frame[viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)].set_transform(placement.homogeneous)
            for k in active:
                T, length = _arrow(points[k, :, i], forces[k, :, i])
                node = frame[f"{ROOT}/forces/{result.point_names[k]}"]
                node.set_transform(T)
                node.set_property("scale", "vector3", [1.0, length, 1.0])
    vis.set_animation(anim, play=True, repetitions=1000)
    side_view(vis, result)


def side_view(vis, result) -> None:
    """Look at the plane of motion from the side (meshcat's camera frame is y-up, z towards us)."""
    import meshcat.transformations as tf

    target, distance = _framing(result)
    vis["/Cameras/default"].set_transform(tf.translation_matrix([target[0], 0.0, target[1]]))
    vis["/Cameras/default/rotated/<object>"].set_property("position", [0.0, 0.0, distance])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#failed {{ position: absolute; top: 0; left: 0; right: 0; z-index: 10; padding: 8px; text-align: center;
  background: #b00020; color: #fff; font: bold 16px sans-serif; }}</style>
</head>
<body>
{banner}<div id="meshcat-pane"></div>
<script>{viewer}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [{commands}];
commands.forEach(function (c) {{
  var bytes = Uint8Array.from(atob(c), function (ch) {{ return ch.charCodeAt(0); }});
  viewer.handle_command_bytearray(bytes);
}});
</script>
</body>
</html>
"""


def export_html(result, path: str | Path, fps: int = FPS) -> Path:
    """Write the animation as one HTML file that plays offline (meshcat's viewer inlined); the
    page of a failed solve says so in its title and in a banner."""
    import html

    import meshcat

    from ocp.storage import write_atomic
    from viz import failure_mark

    recorder = _Recorder()
    vis = meshcat.Visualizer(window=recorder)
    _draw(vis, result, fps)
    viewer_js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    commands = ",\n".join(f'"{base64.b64encode(c).decode()}"' for c in recorder.commands)
    title, banner = f"getup: {result.task}", ""
    mark = failure_mark(result)
    if mark:  # a failed solve must not pass for a result: say so in the tab and over the scene
        title = f"{mark} {title}"
        banner = (f'<div id="failed">{html.escape(mark)}: the motion of {html.escape(result.task)} '
                  'is not a solution</div>\n')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    page = _PAGE.format(title=html.escape(title), banner=banner, viewer=viewer_js, commands=commands)
    return write_atomic(path, page)  # whole or not at all: never a truncated page


def show(result, fps: int = FPS, open_browser: bool = False):
    """Play the animation in a live meshcat viewer (starts a meshcat server on localhost)."""
    import meshcat

    vis = meshcat.Visualizer()
    _draw(vis, result, fps)
    print(f"meshcat viewer: {vis.url()}")
    if open_browser:
        vis.open()
    return vis
