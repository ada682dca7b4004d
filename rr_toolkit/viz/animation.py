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

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.outputs import atomic_output
from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.model.kinematics import _AngleMap
from rr_toolkit.model.registry import robot_definition
from rr_toolkit.model.robot import Robot

__all__ = [
    "CAMERA_FOV_DEG",
    "CAMERA_TILT_RAD",
    "DEFAULT_FPS",
    "GEOMETRIES",
    "camera_view",
    "frame_indices",
    "mesh_files",
    "mesh_source",
    "write_animation",
]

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


def mesh_files(urdf: Path) -> list[Path | None]:
    """Each visual mesh of ``urdf`` as a file: ``None`` where no such file exists.

    ``package://PKG/REST`` is looked up as ``DIR/PKG/REST`` for every folder DIR above the
    URDF (:func:`_package_dirs`: the folder holding the package is one of them), ``file://``
    and absolute paths as they are, relative paths against the URDF's folder.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(urdf).getroot()
    except ET.ParseError:
        return []
    found: list[Path | None] = []
    for mesh in root.iterfind("link/visual/geometry/mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            rest = name[len("package://") :]
            candidates = [Path(d) / rest for d in _package_dirs(urdf)]
        elif name.startswith("file://"):
            candidates = [Path(name[len("file://") :])]
        else:
            candidates = [urdf.resolve().parent / name]
        found.append(next((c for c in candidates if c.is_file()), None))
    return found


def _has_meshes(urdf: Path) -> bool:
    """Whether ``urdf`` has visual meshes and every one of them is a file that exists."""
    files = mesh_files(urdf)
    return bool(files) and all(f is not None for f in files)


def mesh_source(spec: Any) -> dict[str, Any]:
    """:func:`write_animation`'s ``urdf`` and ``lock_joints`` for a scenario's robot ``spec``.

    A robot given by path (``{urdf, frame, lock_joints}``) is drawn with that URDF's meshes;
    a registered robot by name needs nothing (``{}``: its registration knows its URDF).
    """
    if isinstance(spec, dict) and spec.get("urdf"):
        return {"urdf": Path(str(spec["urdf"])), "lock_joints": tuple(spec.get("lock_joints", ()))}
    return {}


def _urdf_of(
    robot: Robot, urdf: str | Path | None, lock_joints: tuple[str, ...] = ()
) -> tuple[Path | None, tuple[str, ...]]:
    """The URDF and locked joints to take meshes from (``None``: the robot's, if registered)."""
    if urdf is not None:
        return Path(urdf), tuple(lock_joints)
    try:
        definition = robot_definition(robot.name)
    except UnknownNameError:
        return None, ()
    return definition.urdf(), definition.locked_joints


def _mesh_source(
    robot: Robot, geometry: str, urdf: str | Path | None, lock_joints: tuple[str, ...] = ()
) -> tuple[Path, tuple[str, ...]] | None:
    """The URDF (and locked joints) to draw meshes from, or ``None`` to draw links."""
    if geometry not in GEOMETRIES:
        raise UnknownNameError("geometry", geometry, GEOMETRIES)
    path, locked = _urdf_of(robot, urdf, lock_joints)
    meshes = path is not None and path.is_file() and _has_meshes(path)
    if geometry == "meshes" and not meshes:
        raise InvalidInputError(
            f"geometry='meshes' but {robot.name} has no URDF whose visual meshes all exist "
            f"({path or 'no URDF known'}); use geometry='links' or pass urdf=PATH"
        )
    if geometry == "links" or not meshes or path is None:
        return None
    return path, locked


#: meshcat's camera: vertical field of view [deg] (three.js PerspectiveCamera(75, ...)).
CAMERA_FOV_DEG = 75.0
#: How far the view turns away from the path's normal, toward its horizontal tangent [rad]:
#: enough to see depth (the arm reaching in), little enough to keep a circle round (cos 0.3 =
#: 0.96 of its width).
CAMERA_TILT_RAD = 0.3
#: A path spanning less than this [m] has no plane to face; the view is then from the front
#: right, a little above.
_FLAT_PATH_M = 0.01
_DEFAULT_VIEW = np.array([0.75, 0.6, 0.4])
#: meshcat's grid is 20 m wide in 0.5 m cells; it is scaled to this many scene sizes.
_GRID_SCENES = 4.0


def _path_normal(path: np.ndarray) -> np.ndarray | None:
    """The normal of the plane ``path`` (k, 3) lies in, or ``None`` for a point or a line."""
    spread = path - path.mean(axis=0)
    _, sizes, axes = np.linalg.svd(spread, full_matrices=False)
    extent = sizes / np.sqrt(max(len(path), 1))
    if len(sizes) < 3 or extent[0] < _FLAT_PATH_M or extent[1] < 0.1 * extent[0]:
        return None
    return np.asarray(axes[2], dtype=float)


def camera_view(
    path: np.ndarray, points: np.ndarray, base: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where the camera looks and where it stands [m, world]: ``(target, position)``.

    The target is the middle of the bounding box of ``points`` (the path and the arm).  The
    camera faces the plane of ``path`` (its least-spread direction), from the side away from
    the robot's ``base`` (so the path is in front of the arm) or, when that is a tie, from
    above, turned by :data:`CAMERA_TILT_RAD` about the vertical; a path without a plane (a
    point, a line) is seen from the front right, a little above.  The distance fits the whole
    bounding sphere in the vertical field of view (:data:`CAMERA_FOV_DEG`).
    """
    low, high = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (low + high)
    radius = max(0.5 * float(np.linalg.norm(high - low)), 0.15)
    normal = _path_normal(path)
    if normal is None:
        direction = _DEFAULT_VIEW / np.linalg.norm(_DEFAULT_VIEW)
    else:
        away = float(np.dot(normal, path.mean(axis=0) - base))
        if abs(away) < 1e-6:
            away = float(normal[2]) or 1.0
        normal = normal * np.sign(away)
        side = np.cross([0.0, 0.0, 1.0], normal)
        if np.linalg.norm(side) < 1e-6:  # a horizontal path, seen from straight above
            side = np.array([1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        direction = math.cos(CAMERA_TILT_RAD) * normal + math.sin(CAMERA_TILT_RAD) * side
        if direction[2] < 0.2:  # never from below the floor: lift the view a little
            direction = direction + np.array([0.0, 0.0, 0.2 - direction[2]])
        direction /= np.linalg.norm(direction)
    distance = 1.1 * radius / math.sin(math.radians(CAMERA_FOV_DEG) / 2)
    return target, target + distance * direction


def _add_camera(vis: Any, path: np.ndarray, points: np.ndarray, base: np.ndarray) -> None:
    """The camera of :func:`camera_view`, and the floor grid and axes at the robot's base.

    meshcat's orbit controls look at the origin of the world, whatever the camera node's
    transform: so the scene (``/meshcat``), the grid and the axes are shifted by −target, and
    the camera stands at ``position − target``.  Positions inside the scene are unchanged.
    """
    tf = _meshcat().transformations
    target, position = camera_view(path, points, base)
    offset = position - target
    vis.set_transform(tf.translation_matrix(-target))
    # meshcat's camera node is y-up: world (x, y, z) is (x, z, -y) there.
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
    )
    size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    scale = max(_GRID_SCENES * size / 20.0, 0.05)
    at_base = tf.translation_matrix(base - target)
    vis["/Grid"].set_transform(at_base @ np.diag([scale, scale, scale, 1.0]))
    vis["/Axes"].set_transform(at_base)


def write_animation(
    log: SimulationLog,
    robot: Robot,
    path: str | Path,
    fps: float = DEFAULT_FPS,
    desired: bool = True,
    *,
    geometry: str = "auto",
    urdf: str | Path | None = None,
    lock_joints: tuple[str, ...] = (),
    title: str = "",
) -> Path:
    """Write the run in ``log`` as one self-contained HTML animation at ``path``; returns it.

    Args:
        log: the closed-loop run (θ, x, x_d per cycle; ``log.t`` [s]).
        robot: the plant robot the run was simulated on (its TRUE model places the links).
        path: the ``.html`` file to write (folders are created; written atomically by
            :func:`rr_toolkit.core.outputs.atomic_output`: a failed write leaves the old file).
        fps: frames per second [1/s] kept from the log (it is decimated to this rate).
        desired: also draw the desired path x_d and a marker on the desired point.
        geometry: one of :data:`GEOMETRIES`.
        urdf: URDF to take the meshes from (default: the registered robot's; a robot built
            with :meth:`Robot.from_urdf` needs it to show meshes: :func:`mesh_source` gives
            it from a scenario's robot table).  ``package://`` and relative mesh paths resolve
            against the URDF's folders; a URDF whose meshes are missing is drawn as links.
        lock_joints: the joints the robot was built with locked (with ``urdf``).
        title: shown in the page's legend and title (default: robot and scenario names).
    """
    if log.cycles == 0 or log.theta.shape[1] != robot.n:
        raise InvalidInputError(
            f"log has {log.cycles} cycles of {log.theta.shape[1]} joint angles; "
            f"{robot.name} needs n={robot.n} and at least one cycle"
        )
    frames = frame_indices(log.t, fps)
    source = _mesh_source(robot, geometry, urdf, tuple(lock_joints))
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
        path_points = log.x_d if desired and np.ptp(log.x_d, axis=0).max() > 0 else log.x
        _add_camera(vis, path_points, np.vstack([arm_points, log.x, path_points]), np.zeros(3))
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
