"""The HTML animation holds the run: the viewer inline, the arm where the TRUE model puts it."""

from __future__ import annotations

import base64
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("meshcat", reason="animations need meshcat (pip install 'rr-toolkit[viz]')")

import umsgpack  # noqa: E402  (a meshcat dependency: its scene commands are msgpack)

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError  # noqa: E402
from rr_toolkit.loop.scenarios import load_scenario, run_scenario  # noqa: E402
from rr_toolkit.loop.simulator import SimulationLog  # noqa: E402
from rr_toolkit.model.registry import robot_definition  # noqa: E402
from rr_toolkit.viz.animation import (  # noqa: E402
    CAMERA_FOV_DEG,
    camera_view,
    frame_indices,
    mesh_files,
    mesh_source,
    write_animation,
)

# The scene stores positions as float64 from the same numbers the test recomputes; 1e-9 m
# only allows for the quaternion/matrix round trip of meshcat's transform helpers.
POSITION_TOL_M = 1e-9


def _run(robot: str, duration_s: float) -> tuple[SimulationLog, Any]:
    scenario = load_scenario("circle").with_overrides(robot=robot, duration_s=duration_s)
    log, _ = run_scenario(scenario, "exact")
    return log, scenario.build_robot()


@pytest.fixture(scope="module")
def jaco2_run() -> tuple[SimulationLog, Any]:
    return _run("jaco2", 2.0)


def _commands(path: Path) -> list[dict[str, Any]]:
    """The meshcat commands embedded in the page, decoded."""
    blobs = re.findall(r'base64,([A-Za-z0-9+/=]+)"', path.read_text(encoding="utf-8"))
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def _tracks(commands: list[dict[str, Any]]) -> dict[str, dict[str, list[Any]]]:
    """{node path: {track name: [values per frame]}} of the page's animation."""
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    return {
        a["path"]: {t["name"]: [k["value"] for k in t["keys"]] for t in a["clip"]["tracks"]}
        for a in animation["animations"]
    }


def test_frame_indices_decimate_to_the_frame_rate() -> None:
    t = np.arange(20_000) * 1e-3  # 20 s at 1 kHz
    rows = frame_indices(t, 25.0)
    assert rows[0] == 0 and rows[-1] == len(t) - 1
    assert len(rows) == 501
    assert np.allclose(np.diff(t[rows])[:-1], 0.04)
    with pytest.raises(InvalidInputError, match="fps"):
        frame_indices(t, 0.0)
    with pytest.raises(InvalidInputError, match="no cycles"):
        frame_indices(t[:0], 25.0)


def test_links_follow_the_true_model(jaco2_run: tuple[SimulationLog, Any], tmp_path: Path) -> None:
    log, robot = jaco2_run
    path = write_animation(log, robot, tmp_path / "run.html", fps=10.0)
    page = path.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in page  # the viewer is inline ...
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=", page)  # ... nothing fetched
    assert "<title>jaco2 - circle - exact</title>" in page
    tracks = _tracks(_commands(path))
    rows = frame_indices(log.t, 10.0)
    assert np.allclose(tracks["/meshcat/ee"][".position"], log.x[rows], atol=POSITION_TOL_M)
    assert np.allclose(tracks["/meshcat/desired"][".position"], log.x_d[rows])
    # link i is the cylinder from joint origin i to i + 1: its centre is their midpoint
    points = np.array([robot.true_model.joint_positions(log.theta[r]) for r in rows])
    middle = 0.5 * (points[:, 2] + points[:, 3])
    assert np.allclose(tracks["/meshcat/arm/link2"][".position"], middle, atol=POSITION_TOL_M)
    # the traced path appears piece by piece: hidden at first, visible by the end
    shown = [v for p, v in tracks.items() if p.startswith("/meshcat/paths/traced/")]
    assert shown[0][".visible"] == [True]
    assert all(v[".visible"] == [False, True] for v in shown[1:])


def test_file_size_follows_the_frame_rate(
    jaco2_run: tuple[SimulationLog, Any], tmp_path: Path
) -> None:
    log, robot = jaco2_run
    slow = write_animation(log, robot, tmp_path / "slow.html", fps=5.0).stat().st_size
    fast = write_animation(log, robot, tmp_path / "fast.html", fps=50.0).stat().st_size
    assert slow < fast


def test_no_server_is_left_running(jaco2_run: tuple[SimulationLog, Any], tmp_path: Path) -> None:
    children = Path(f"/proc/self/task/{os.getpid()}/children")
    if not children.exists():
        pytest.skip("needs Linux's /proc to list child processes")
    before = set(children.read_text().split())
    log, robot = jaco2_run
    write_animation(log, robot, tmp_path / "run.html", fps=2.0)
    assert set(children.read_text().split()) <= before  # meshcat's server was stopped


def test_meshes_come_from_the_urdf(tmp_path: Path) -> None:
    log, robot = _run("panda", 0.2)
    path = write_animation(log, robot, tmp_path / "panda.html", fps=10.0)
    commands = _commands(path)
    meshes = [c["path"] for c in commands if c["type"] == "set_object"]
    assert any(p.startswith("/meshcat/arm/visuals/panda_link0") for p in meshes)
    assert any(p.startswith("/meshcat/arm/visuals/panda_hand") for p in meshes)
    tracks = _tracks(commands)
    link7 = [p for p in tracks if p.startswith("/meshcat/arm/visuals/panda_link7")]
    assert link7 and len(tracks[link7[0]][".position"]) == len(frame_indices(log.t, 10.0))


def test_bad_arguments_are_named(jaco2_run: tuple[SimulationLog, Any], tmp_path: Path) -> None:
    log, robot = jaco2_run
    with pytest.raises(UnknownNameError, match="geometry 'mesh'.*auto, links, meshes"):
        write_animation(log, robot, tmp_path / "a.html", geometry="mesh")
    with pytest.raises(InvalidInputError, match="no URDF whose visual meshes all exist"):
        write_animation(log, robot, tmp_path / "a.html", geometry="meshes")
    _, panda = _run("panda", 0.01)
    with pytest.raises(InvalidInputError, match="n=7"):
        write_animation(log, panda, tmp_path / "a.html")
    with pytest.raises(InvalidInputError, match="moves 9 joints but the run has n=6"):
        write_animation(log, robot, tmp_path / "a.html", urdf=robot_definition("panda").urdf())
    assert not (tmp_path / "a.html").exists()


# ------------------------------------------------------------------ framing and meshes
def _on_screen(points: np.ndarray, target: np.ndarray, position: np.ndarray) -> np.ndarray:
    """``points`` as meshcat's camera (z up, looking at ``target``) shows them: (x, y) / depth.

    Screen pixels are these times a constant the same for both axes, so width / height on the
    screen is the ratio of their ranges.
    """
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - position
    depth = rel @ forward
    assert np.all(depth > 0), "a point is behind the camera"
    return np.column_stack([rel @ right, rel @ up]) / depth[:, None]


def _roundness(screen: np.ndarray) -> float:
    """The on-screen ellipse's narrow width over its long one (1: a circle seen face-on).

    From the principal axes of the projected points, so a thin ellipse lying diagonally on
    the screen (edge-on) is thin, whatever its bounding box.
    """
    sizes = np.linalg.svd(screen - screen.mean(axis=0), compute_uv=False)
    return float(sizes[-1] / sizes[0])


def test_the_camera_faces_the_chapter_circle(jaco2_run: tuple[SimulationLog, Any]) -> None:
    """The circle's plane is turned 45 degrees about x: seen from the old fixed direction it
    was a thin ellipse (narrow width < half the long one); the camera now faces it."""
    log, robot = jaco2_run
    arm = np.vstack([robot.true_model.joint_positions(theta) for theta in log.theta[::50]])
    points = np.vstack([arm, log.x, log.x_d])
    target, position = camera_view(log.x_d, points, np.zeros(3))
    circle = load_scenario("circle").with_overrides(duration_s=12.6)
    full, _ = run_scenario(circle, "jmpi")  # a whole turn of x_d
    roundness = _roundness(_on_screen(full.x_d, target, position))
    assert roundness >= 0.5, roundness  # its narrow width at least half its long one
    old_view = target + np.linalg.norm(np.ptp(points, axis=0)) * np.array([0.75, 0.6, 0.4])
    old = _roundness(_on_screen(full.x_d, target, old_view))
    assert old < 0.5, old  # the measure tells the two views apart (edge-on: about 0.13)
    half_fov = np.tan(np.radians(CAMERA_FOV_DEG) / 2)
    assert np.all(np.abs(_on_screen(points, target, position)) < half_fov)  # all in view


def test_the_grid_sits_at_the_base(jaco2_run: tuple[SimulationLog, Any], tmp_path: Path) -> None:
    log, robot = jaco2_run
    path = write_animation(log, robot, tmp_path / "run.html", fps=2.0)
    (grid,) = [c for c in _commands(path) if c["type"] == "set_transform" and c["path"] == "/Grid"]
    (scene,) = [
        c for c in _commands(path) if c["type"] == "set_transform" and c["path"] == "/meshcat"
    ]
    matrix = np.array(grid["matrix"]).reshape(4, 4).T  # column-major, as three.js stores it
    shift = np.array(scene["matrix"]).reshape(4, 4).T[:3, 3]  # the scene, moved by -target
    assert np.allclose(matrix[:3, 3], shift)  # the grid moved with it: at the base (0, 0, 0)
    assert np.linalg.norm(shift) > 0.1  # the target is the path and arm, not the base
    assert 0.05 <= matrix[0, 0] < 1.0  # 0.5 m cells scaled to the scene (not 20 m to the horizon)


def _ur5() -> Path:
    import importlib.metadata

    robots = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots"
    )
    return Path(str(robots)) / "ur_description" / "urdf" / "ur5_robot.urdf"


def test_a_ur5_by_path_animates_with_its_meshes(tmp_path: Path) -> None:
    spec = {"urdf": str(_ur5()), "frame": "tool0"}
    scenario = load_scenario("circle").with_overrides(robot=spec, duration_s=0.2)
    log, _ = run_scenario(scenario, "exact")
    assert all(f is not None for f in mesh_files(_ur5()))  # package:// paths resolved
    path = write_animation(
        log, scenario.build_robot(), tmp_path / "ur5.html", fps=10.0, **mesh_source(scenario.robot)
    )
    drawn = [c["path"] for c in _commands(path) if c["type"] == "set_object"]
    assert any(p.startswith("/meshcat/arm/visuals/") for p in drawn)
    assert not any(p.startswith("/meshcat/arm/link") for p in drawn)


def test_a_urdf_whose_meshes_are_missing_is_drawn_as_links(tmp_path: Path) -> None:
    copy = tmp_path / "ur5_robot.urdf"  # away from its package: no mesh resolves
    copy.write_text(_ur5().read_text(encoding="utf-8"), encoding="utf-8")
    assert mesh_files(copy) and all(f is None for f in mesh_files(copy))
    scenario = load_scenario("circle").with_overrides(
        robot={"urdf": str(copy), "frame": "tool0"}, duration_s=0.1
    )
    log, _ = run_scenario(scenario, "exact")
    path = write_animation(
        log, scenario.build_robot(), tmp_path / "ur5.html", fps=10.0, **mesh_source(scenario.robot)
    )
    drawn = [c["path"] for c in _commands(path) if c["type"] == "set_object"]
    assert any(p.startswith("/meshcat/arm/link") for p in drawn)
    assert not any(p.startswith("/meshcat/arm/visuals/") for p in drawn)
    assert mesh_source("jaco2") == {}
