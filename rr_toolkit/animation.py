"""A closed-loop run as one self-contained 3-D animation (HTML, opens offline).

Built on meshcat (``pip install 'rr-toolkit[viz]'``): the scene is sent to a meshcat server that
runs on this machine for the few seconds it takes, and meshcat's static HTML export
(``Visualizer.static_html``) writes the viewer's JavaScript, the meshes and the animation into
one file, so it needs no network.  Robots with meshes (``kinova``, ``panda``, URDFs with visual
elements) are drawn by Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer`; robots
without (the DH-generated ``jaco2``) as cylinders between the joint origins of the TRUE model.
The desired path x_d is a blue line, the end-effector path x is drawn in red as it is traced,
and meshcat's panel has play, pause, reset and a time slider.  Opening the file with
``#t=SECONDS`` after its name shows that moment, paused.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import InvalidInputError, RRToolkitError, UnknownNameError
from .outputs import atomic_output
from .robot import Robot, _AngleMap, robot_definition
from .simulator import SimulationLog

__all__ = ["DEFAULT_FPS", "GEOMETRIES", "frame_indices", "write_animation"]

#: Frames per second of the animation: smooth enough to follow the arm, and it keeps the 20 s
#: chapter circle under 2 MB (most of which is meshcat's viewer itself, ~0.85 MB).
DEFAULT_FPS = 25.0
#: How the arm is drawn: ``meshes`` (the URDF's visual meshes), ``links`` (cylinders between
#: joint origins) or ``auto`` (meshes when the URDF has them, else links).
GEOMETRIES = ("auto", "meshes", "links")

_DESIRED_RGB = 0x1F77B4  # matplotlib's tab:blue, as in the PNG figures
_TRACED_RGB = 0xD62728  # tab:red
_LINK_RGB = 0x9A9A9A
_JOINT_RGB = 0x404040
_TRACE_SEGMENTS = 60  # the traced path appears in this many pieces as time goes on

_DESIRED_ITEM = '<span style="color:#1f77b4">&#9632;</span> desired path x<sub>d</sub> &nbsp; '
_PAGE_EXTRAS = """
<div id="rr-legend" style="position:fixed;left:8px;bottom:8px;font:13px sans-serif;
  background:rgba(255,255,255,.85);padding:6px 8px;border-radius:4px">
  <b>{title}</b><br>
  {desired}<span style="color:#d62728">&#9632;</span> end-effector path x<br>
  play / pause / time: the panel at the top right (Animations &rsaquo; default)
</div>
<div id="rr-errors" style="display:none;position:fixed;left:0;top:0;right:0;padding:8px;
  background:#b00020;color:#fff;font:14px sans-serif"></div>
<script>
(function () {{
  var box = document.getElementById("rr-errors");
  function show(text) {{
    box.style.display = "block";
    box.textContent += "viewer error: " + text + " ";
  }}
  window.addEventListener("error", function (e) {{ show(e.message); }});
  window.addEventListener("unhandledrejection", function (e) {{ show(String(e.reason)); }});
  function seek() {{
    var m = /t=([0-9.]+)/.exec(window.location.hash);
    var a = viewer.animator;
    if (!m) return;
    if (!(a.duration > 0)) {{ window.setTimeout(seek, 50); return; }}
    var t = Math.min(parseFloat(m[1]), a.duration);
    a.pause(); a.seek(t); a.display_progress(t);
  }}
  viewer.gui.open();  // show play / pause / time without a click, the scene tree folded
  var scene = viewer.gui.__folders && viewer.gui.__folders["Scene"];
  if (scene) scene.close();
  window.addEventListener("hashchange", seek);
  window.addEventListener("load", seek);
}})();
</script>
"""


def _meshcat() -> Any:
    try:
        import meshcat
    except ImportError as exc:
        raise RRToolkitError(
            "animations need meshcat; install it with: pip install 'rr-toolkit[viz]'"
        ) from exc
    return meshcat


@contextlib.contextmanager
def _meshcat_session() -> Iterator[Any]:
    """A meshcat Visualizer on a local server that is stopped on exit (nothing left running)."""
    meshcat = _meshcat()
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL; we print JSON
        vis = meshcat.Visualizer()
    try:
        yield vis
    finally:
        vis.window.zmq_socket.close(linger=0)
        proc = vis.window.server_proc
        if proc is not None:
            proc.kill()
            proc.wait()


def frame_indices(t_s: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the log rows shown at ``fps`` frames per second [1/s] (first and last kept)."""
    if not (math.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be a finite value > 0 [frames/s], got {fps}")
    if t_s.size == 0:
        raise InvalidInputError("the log has no cycles: nothing to animate")
    times = np.arange(t_s[0], t_s[-1], 1.0 / fps)
    indices = np.searchsorted(t_s, times)
    return np.unique(np.append(indices, t_s.size - 1))


def _line(meshcat: Any, points: np.ndarray, color: int, width: float = 2.0) -> Any:
    g = meshcat.geometry
    return g.Line(
        g.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32)),
        g.LineBasicMaterial(color=color, linewidth=width),
    )


def _segment_transform(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Homogeneous transform putting meshcat's y-axis cylinder from ``start`` to ``end``."""
    axis = end - start
    y = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(y, helper)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    transform = np.eye(4)
    transform[:3, :3] = np.column_stack([x, y, z])
    transform[:3, 3] = 0.5 * (start + end)
    return transform


class _LinkArm:
    """Cylinders between the TRUE model's joint origins, a sphere at each joint."""

    def __init__(self, robot: Robot, theta0: np.ndarray, meshcat: Any, vis: Any) -> None:
        self._model = robot.true_model
        points = self._model.joint_positions(theta0)
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        #: Segments between distinct points (coincident joint origins draw nothing).
        self._segments = [i for i, length in enumerate(lengths) if length > 1e-6]
        reach = float(np.sum(lengths))
        radius = max(0.02 * reach, 0.01)
        g = meshcat.geometry
        tf = meshcat.transformations
        for i in self._segments:
            node = vis[f"arm/link{i}"]
            node.set_object(
                g.Cylinder(float(lengths[i]), radius), g.MeshLambertMaterial(color=_LINK_RGB)
            )
            joint = node["joint"]
            joint.set_object(g.Sphere(1.4 * radius), g.MeshLambertMaterial(color=_JOINT_RGB))
            joint.set_transform(tf.translation_matrix([0.0, -0.5 * lengths[i], 0.0]))

    def show(self, target: Any, theta: np.ndarray) -> None:
        points = self._model.joint_positions(theta)
        for i in self._segments:
            target[f"arm/link{i}"].set_transform(_segment_transform(points[i], points[i + 1]))


class _MeshArm:
    """The URDF's visual meshes, placed by Pinocchio's MeshcatVisualizer."""

    def __init__(self, urdf: Path, locked_joints: tuple[str, ...], n: int, vis: Any) -> None:
        from pinocchio.visualize import MeshcatVisualizer

        model, _, visual = pin.buildModelsFromUrdf(str(urdf), package_dirs=_package_dirs(urdf))
        if locked_joints:
            ids = [model.getJointId(name) for name in locked_joints]
            model, (visual,) = pin.buildReducedModel(model, [visual], ids, pin.neutral(model))
        if model.nv != n:
            raise InvalidInputError(
                f"{urdf} moves {model.nv} joints but the run has n={n} joint angles; pass the "
                "URDF the robot was built from"
            )
        for obj in visual.geometryObjects:
            # Without a file name MeshcatVisualizer sends the mesh Pinocchio loaded as binary
            # triangle arrays instead of the Collada text: panda's file is 4 MB instead of 15.
            obj.meshPath = ""
        self._angles = _AngleMap(model)
        self._viz = MeshcatVisualizer(model, None, visual)
        self._viz.initViewer(viewer=vis)
        self._viz.loadViewerModel(rootNodeName="arm")

    def show(self, target: Any, theta: np.ndarray) -> None:
        viz = self._viz
        viewer, viz.viewer = viz.viewer, target  # display() records into the animation frame
        try:
            viz.display(self._angles(theta))
        finally:
            viz.viewer = viewer


def _package_dirs(urdf: Path) -> list[str]:
    """Folders ``package://`` mesh paths resolve against: the URDF's ancestors."""
    return [str(parent) for parent in urdf.resolve().parents]


def _has_meshes(urdf: Path) -> bool:
    text = urdf.read_text(encoding="utf-8", errors="replace")
    return "<visual" in text and "<mesh" in text


def _urdf_of(robot: Robot, urdf: str | Path | None) -> tuple[Path | None, tuple[str, ...]]:
    """The URDF and locked joints to take meshes from (``None``: the robot's, if registered)."""
    if urdf is not None:
        return Path(urdf), ()
    try:
        definition = robot_definition(robot.name)
    except UnknownNameError:
        return None, ()
    return definition.urdf(), definition.locked_joints


def _mesh_source(
    robot: Robot, geometry: str, urdf: str | Path | None
) -> tuple[Path, tuple[str, ...]] | None:
    """The URDF (and locked joints) to draw meshes from, or ``None`` to draw links."""
    if geometry not in GEOMETRIES:
        raise UnknownNameError("geometry", geometry, GEOMETRIES)
    path, locked = _urdf_of(robot, urdf)
    meshes = path is not None and path.is_file() and _has_meshes(path)
    if geometry == "meshes" and not meshes:
        raise InvalidInputError(
            f"geometry='meshes' but {robot.name} has no URDF with visual meshes "
            f"({path or 'no URDF known'}); use geometry='links' or pass urdf=PATH"
        )
    if geometry == "links" or not meshes or path is None:
        return None
    return path, locked


def _add_camera(vis: Any, points: np.ndarray) -> None:
    """Orbit around the middle of everything drawn, from a distance that shows it all."""
    tf = _meshcat().transformations
    low, high = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (low + high)
    size = max(float(np.linalg.norm(high - low)), 0.3)
    offset = size * np.array([0.75, 0.6, 0.4])  # from the front right, a little above
    vis["/Cameras/default"].set_transform(tf.translation_matrix(centre))
    # meshcat's camera node is y-up: world (x, y, z) is (x, z, -y) there.
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
    )


def write_animation(
    log: SimulationLog,
    robot: Robot,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    desired: bool = True,
    *,
    geometry: str = "auto",
    urdf: str | Path | None = None,
    title: str = "",
) -> Path:
    """Write the run in ``log`` as one self-contained HTML animation at ``path``; returns it.

    Args:
        log: the closed-loop run (θ, x, x_d per cycle; ``log.t`` [s]).
        robot: the plant robot the run was simulated on (its TRUE model places the links).
        path: the ``.html`` file to write (folders are created; written atomically by
            :func:`rr_toolkit.outputs.atomic_output`: a failed write leaves the old file).
        fps: frames per second [1/s] kept from the log (it is decimated to this rate).
        desired: also draw the desired path x_d and a marker on the desired point.
        geometry: one of :data:`GEOMETRIES`.
        urdf: URDF to take the meshes from (default: the registered robot's; a robot built
            with :meth:`Robot.from_urdf` needs it to show meshes).
        title: shown in the page's legend and title (default: robot and scenario names).
    """
    if log.cycles == 0 or log.theta.shape[1] != robot.n:
        raise InvalidInputError(
            f"log has {log.cycles} cycles of {log.theta.shape[1]} joint angles; "
            f"{robot.name} needs n={robot.n} and at least one cycle"
        )
    frames = frame_indices(log.t, fps)
    source = _mesh_source(robot, geometry, urdf)
    meshcat = _meshcat()
    title = title or " - ".join(
        str(v) for v in (robot.name, log.meta.get("scenario"), log.meta.get("solver")) if v
    )
    path = Path(path)
    with _meshcat_session() as vis:
        arm: _LinkArm | _MeshArm = (
            _LinkArm(robot, log.theta[0], meshcat, vis)
            if source is None
            else _MeshArm(*source, robot.n, vis)
        )
        _add_paths(meshcat, vis, log, frames, desired)
        arm_points = np.vstack([robot.true_model.joint_positions(log.theta[i]) for i in frames])
        _add_camera(vis, np.vstack([arm_points, log.x, log.x_d if desired else log.x]))
        animation = meshcat.animation.Animation(default_framerate=fps)
        for frame, row in enumerate(frames):
            with animation.at_frame(vis, frame) as target:
                arm.show(target, log.theta[row])
                target["ee"].set_transform(meshcat.transformations.translation_matrix(log.x[row]))
                if desired:
                    target["desired"].set_transform(
                        meshcat.transformations.translation_matrix(log.x_d[row])
                    )
        _add_trace_reveal(animation, vis, len(frames))
        vis.set_animation(animation, play=True, repetitions=1000)
        html = vis.static_html()
    html = html.replace("<title>MeshCat</title>", f"<title>{_escape(title)}</title>", 1)
    extras = _PAGE_EXTRAS.format(title=_escape(title), desired=_DESIRED_ITEM if desired else "")
    html = html.replace("</body>", extras + "</body>", 1)
    with atomic_output(path, what="animation file", suffixes=(".html",)) as handle:
        handle.write(html)
    return path


def _trace_pieces(cycles: int) -> list[tuple[int, int]]:
    """Row ranges (start, stop) of the traced path's pieces (overlapping by one row)."""
    edges = np.unique(np.linspace(0, cycles - 1, _TRACE_SEGMENTS + 1).astype(int))
    return [(int(a), int(b) + 1) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _add_paths(
    meshcat: Any, vis: Any, log: SimulationLog, frames: np.ndarray, desired: bool
) -> None:
    """The desired path (static), the traced path's pieces and the two point markers."""
    g = meshcat.geometry
    x = log.x[frames]
    if desired:
        vis["paths/desired"].set_object(_line(meshcat, log.x_d[frames], _DESIRED_RGB))
        vis["desired"].set_object(g.Sphere(0.012), g.MeshLambertMaterial(color=_DESIRED_RGB))
    for k, (start, stop) in enumerate(_trace_pieces(len(frames))):
        vis[f"paths/traced/{k}"].set_object(_line(meshcat, x[start:stop], _TRACED_RGB, 3.0))
    vis["ee"].set_object(g.Sphere(0.015), g.MeshLambertMaterial(color=_TRACED_RGB))


def _add_trace_reveal(animation: Any, vis: Any, frame_count: int) -> None:
    """Each piece of the traced path turns visible when the end effector reaches it."""
    for k, (start, _) in enumerate(_trace_pieces(frame_count)):
        with animation.at_frame(vis, 0) as target:
            target[f"paths/traced/{k}"].set_property("visible", "boolean", start == 0)
        if start > 0:
            with animation.at_frame(vis, start) as target:
                target[f"paths/traced/{k}"].set_property("visible", "boolean", True)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
