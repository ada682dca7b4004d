"""Issue 23, "bounded before the run": every resource a configuration implies is checked.

Cycles (``duration_s / dt_s``), waypoints, the nesting of a scenario TOML, the length of a
``base`` chain and the joint count of a model are refused against the limits of
:mod:`rr_toolkit.core.limits` before anything is built, with the estimate in the message; from the
command line that is exit 2 and one line.  A robot's memory grows linearly in its joints,
apart from Pinocchio's own ``Data`` (the module docstring of :mod:`rr_toolkit.core.limits`).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

import numpy as np
import pinocchio as pin
import pytest
from urdfs import chain_urdf

from rr_toolkit.cli import main
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.limits import (
    MAX_BASE_DEPTH,
    MAX_CONTROL_CYCLES,
    MAX_JOINTS,
    MAX_SCENARIO_FILE_BYTES,
    MAX_TOML_DEPTH,
    MAX_WAYPOINTS,
    nesting_depth,
    toml_nesting_bound,
)
from rr_toolkit.loop.scenarios import Scenario, load_scenario
from rr_toolkit.loop.trajectories import Waypoints, build_trajectory, waypoints_from_csv
from rr_toolkit.model.robot import Robot


def _refused_by_cli(argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]) -> None:
    """``rr-toolkit ARGV`` exits 2 with one line on stderr holding ``fragment``, no traceback."""
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert fragment in lines[0]


# ------------------------------------------------------------------------------ control cycles
@pytest.mark.parametrize(
    ("duration_s", "dt_s", "fragment"),
    [
        (1e308, 1e-308, "= inf control cycles"),  # 1e308 / 1e-308 overflows to inf
        (2e6, 1e-3, "= 2e+09 control cycles"),
        (1e300, 1.0, "= 1e+300 control cycles"),
    ],
)
def test_a_run_of_too_many_cycles_is_refused_with_the_estimate(
    duration_s: float, dt_s: float, fragment: str
) -> None:
    with pytest.raises(InvalidInputError, match="MAX_CONTROL_CYCLES") as info:
        Scenario(duration_s=duration_s, dt_s=dt_s)
    assert fragment in str(info.value)


def test_the_cycle_limit_itself_is_accepted() -> None:
    dt_s = 1e-3
    scenario = Scenario(duration_s=MAX_CONTROL_CYCLES * dt_s, dt_s=dt_s)  # exactly 1e9 cycles
    assert scenario.duration_s / scenario.dt_s == MAX_CONTROL_CYCLES
    with pytest.raises(InvalidInputError, match="control cycles"):
        Scenario(duration_s=MAX_CONTROL_CYCLES * dt_s * 1.001, dt_s=dt_s)


@pytest.mark.parametrize("duration_s", [0.0006, 0.000999, 1e-9])
def test_a_duration_shorter_than_one_period_is_refused(duration_s: float) -> None:
    # 0.0006 s rounds to one cycle of 1 ms: the simulator would have run it.
    with pytest.raises(InvalidInputError, match="shorter than one control period"):
        Scenario(duration_s=duration_s, dt_s=1e-3)


def test_one_period_exactly_is_a_run() -> None:
    assert Scenario(duration_s=1e-3, dt_s=1e-3).duration_s == 1e-3


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--duration", "1e308", "--dt", "1e-308"], "inf control cycles"),
        (["--duration", "0.0006"], "shorter than one control period"),
        (["--duration", "2e6"], "2e+09 control cycles"),
    ],
)
def test_the_command_line_refuses_the_run_length_with_exit_2(
    argv: list[str], fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.csv"
    _refused_by_cli(["simulate", *argv, "--out", str(out)], fragment, capsys)
    assert not out.exists()


# ----------------------------------------------------------------------------------- waypoints
def _points(count: int) -> list[list[float]]:
    return [[0.3, 0.4, 0.4 - 1e-5 * i] for i in range(count)]


def test_a_million_inline_waypoints_are_refused_before_they_are_checked() -> None:
    table = {"kind": "waypoints", "points": _points(10**6), "durations_s": [1.0] * 10**6}
    with pytest.raises(InvalidInputError, match="has 1000000 points, over the limit of 10000"):
        build_trajectory(table)
    with pytest.raises(InvalidInputError, match="MAX_WAYPOINTS"):
        Waypoints(np.zeros((10**6, 3)), np.ones(10**6), True)


def test_the_waypoint_limit_itself_is_accepted() -> None:
    points = _points(MAX_WAYPOINTS)
    path = build_trajectory(
        {"kind": "waypoints", "points": points, "durations_s": [0.01] * MAX_WAYPOINTS}
    )
    assert isinstance(path, Waypoints) and path.points.shape == (MAX_WAYPOINTS, 3)
    with pytest.raises(InvalidInputError, match=f"has {MAX_WAYPOINTS + 1} points"):
        build_trajectory(
            {"kind": "waypoints", "points": [*points, [0.3, 0.3, 0.3]], "durations_s": [0.01]}
        )


def test_a_waypoint_file_over_the_limit_is_refused_without_reading_it_all(
    tmp_path: Path,
) -> None:
    path = tmp_path / "many.csv"
    rows = "".join(f"0.3,0.4,{0.4 - 1e-6 * i:.7f},0.01\n" for i in range(3 * MAX_WAYPOINTS))
    path.write_text("x,y,z,duration_s\n" + rows, encoding="utf-8")
    with pytest.raises(InvalidInputError, match=f"has more than {MAX_WAYPOINTS} points"):
        waypoints_from_csv(path)
    small = tmp_path / "small.csv"
    small.write_text("x,y,z,duration_s\n0.3,0.4,0.4,1\n0.3,0.3,0.4,\n", encoding="utf-8")
    assert waypoints_from_csv(small).points.shape == (2, 3)


# ------------------------------------------------------------------------- scenario TOML files
def _deep_texts(depth: int) -> dict[str, str]:
    """Scenario texts nesting ``depth`` levels: inline arrays, inline tables, dotted headers."""
    return {
        "arrays": "x = " + "[" * depth + "]" * depth + "\n",
        "inline tables": "x = " + "{a = " * depth + "1" + "}" * depth + "\n",
        "dotted header": "[" + ".".join(["a"] * depth) + "]\n",
        "dotted key": ".".join(["a"] * depth) + " = 1\n",
    }


@pytest.mark.parametrize("depth", [MAX_TOML_DEPTH + 1, 5_000, 100_000])
def test_deeply_nested_toml_is_refused_without_a_recursion_error(
    depth: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for kind, text in _deep_texts(depth).items():
        path = tmp_path / f"{kind.replace(' ', '_')}.toml"
        path.write_text(text, encoding="utf-8")
        with pytest.raises(InvalidInputError, match="MAX_TOML_DEPTH"):
            load_scenario(path)
        _refused_by_cli(["simulate", "--scenario", str(path)], "deeper than 16 levels", capsys)


def test_nesting_within_the_limit_reaches_the_key_checks(tmp_path: Path) -> None:
    # 15 levels under the top-level table: parsed, then refused for the unknown key only.
    path = tmp_path / "deep_ok.toml"
    depth = MAX_TOML_DEPTH - 1
    path.write_text("x = " + "[" * depth + "]" * depth + "\n", encoding="utf-8")
    with pytest.raises(InvalidInputError, match="unknown scenario key 'x'"):
        load_scenario(path)


def test_the_nesting_estimate_skips_strings_and_comments_and_refuses_nothing_valid() -> None:
    # The estimate (a linear pre-filter) never exceeds the parsed depth: a file within the
    # limit is never refused by it (floats' and strings' dots are not key parts).
    texts = [
        ".".join(["a"] * MAX_TOML_DEPTH) + " = 1.5",  # 16 parts: 17 levels, refused anyway
        "[" + ".".join(["a"] * (MAX_TOML_DEPTH - 2)) + "]\nx = 1.5",
        'name = "a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s.t"',
        "name = 'a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s.t'",
        'name = "x\\"[[[[[[[[[[[[[[[[[[[[[["',
        'doc = """\n[[[[[[[[[[[[[[[[[[[[\n"""',
        "k = 1.5 # a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s.t",
        "[trajectory]\nkind = 'waypoints'\npoints = [[0.3, 0.4, 0.4], [0.3, 0.3, 0.4]]",
        "[robot]\nurdf = 'arm.urdf'\nframe = 'tool'\nlock_joints = ['a', 'b']",
        "[a.b]\nc = [[1]]",
        "x = [{a.b = 1.5}, {c = 2.5}]",
        "points = [\n  [0.3, 0.4, 0.4],\n  [0.3, 0.3, 0.4],\n]\nk = 8.0",
        "[[runs]]\nsolver.name = 'osqp'\nt = 1979-05-27T07:32:00.999",
    ]
    for text in texts:
        exact = nesting_depth(tomllib.loads(text), 100)
        estimate = toml_nesting_bound(text, 100)
        assert estimate <= exact, (text, exact, estimate)
    for text in _deep_texts(10).values():  # one construct: the estimate is exact
        assert toml_nesting_bound(text, 100) == nesting_depth(tomllib.loads(text), 100)


def test_nesting_depth_counts_levels_iteratively_and_stops_early() -> None:
    assert nesting_depth(1.5, 10) == 0
    assert nesting_depth({"a": [[1], 2]}, 10) == 3
    deep: list[object] = []
    for _ in range(200_000):  # far beyond the interpreter's recursion limit
        deep = [deep]
    assert nesting_depth(deep, 17) == 17


def test_a_scenario_file_over_the_size_limit_is_refused_before_parsing(tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    path.write_text("# " + "x" * MAX_SCENARIO_FILE_BYTES + "\n", encoding="utf-8")
    with pytest.raises(InvalidInputError, match="MAX_SCENARIO_FILE_BYTES"):
        load_scenario(path)


def _base_chain(folder: Path, files: int) -> Path:
    """``b0.toml`` naming ``b1.toml`` as its base ... ``files`` files in all; the last is plain."""
    for i in range(files):
        text = f'base = "b{i + 1}.toml"\n' if i < files - 1 else "duration_s = 0.01\n"
        (folder / f"b{i}.toml").write_text(text, encoding="utf-8")
    return folder / "b0.toml"


def test_a_base_chain_of_1500_files_is_refused_without_a_recursion_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = _base_chain(tmp_path, 1500)
    with pytest.raises(InvalidInputError, match="MAX_BASE_DEPTH"):
        load_scenario(first)
    assert main(["simulate", "--scenario", str(first)]) == 2
    err = capsys.readouterr().err
    assert "more than 32 'base' files" in err and len(err.splitlines()) == 1
    # The first and the last file are named, not every file of the chain in turn.
    assert err.count("b0.toml") == 1 and "b1.toml" not in err and "b32.toml" in err


def test_a_base_chain_at_the_limit_loads(tmp_path: Path) -> None:
    assert load_scenario(_base_chain(tmp_path, MAX_BASE_DEPTH)).duration_s == 0.01
    longer = tmp_path / "longer"
    longer.mkdir()
    with pytest.raises(InvalidInputError, match="MAX_BASE_DEPTH"):
        load_scenario(_base_chain(longer, MAX_BASE_DEPTH + 1))


# --------------------------------------------------------------------------------- model size
def test_a_model_over_the_joint_limit_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "chain.urdf"
    path.write_text(chain_urdf(300), encoding="utf-8")
    with pytest.raises(InvalidInputError, match="has 300 movable joints.*MAX_JOINTS"):
        Robot.from_urdf(path, "ee")
    _refused_by_cli(
        ["simulate", "--robot", str(path), "--frame", "ee"], "over the limit of 100", capsys
    )
    path.write_text(chain_urdf(MAX_JOINTS + 1), encoding="utf-8")
    with pytest.raises(InvalidInputError, match=f"has {MAX_JOINTS + 1} movable joints"):
        Robot.from_urdf(path, "ee")
    # Locking a joint brings it back under the limit.
    assert Robot.from_urdf(path, "ee", locked_joints=("j3",)).n == MAX_JOINTS


def _toolkit_bytes(value: object, seen: set[int], depth: int = 0) -> int:
    """Bytes of the numpy arrays reachable from ``value``'s attributes (Pinocchio not counted)."""
    if id(value) in seen or depth > 4:
        return 0
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        return int(value.nbytes) if value.base is None else 0  # views cost nothing
    if isinstance(value, (list, tuple)):
        return sum(_toolkit_bytes(v, seen, depth + 1) for v in value)
    if isinstance(value, dict):
        return sum(_toolkit_bytes(v, seen, depth + 1) for v in value.values())
    if hasattr(value, "__dict__") and type(value).__module__.startswith("rr_toolkit"):
        return sum(_toolkit_bytes(v, seen, depth + 1) for v in vars(value).values())
    return 0


def _pinocchio_sizes(robot: Robot) -> list[int]:
    """``nv`` of every Pinocchio model the robot keeps (each has a ``Data`` of 32·nv³ bytes)."""
    return [
        robot._model.nv,
        robot.true_model._model.nv,
        robot._query._model.nv,
        robot._regressor._model.nv,
    ]


def test_what_a_robot_keeps_grows_linearly_in_its_joints(tmp_path: Path) -> None:
    robots = {}
    for joints in (20, 40):
        path = tmp_path / f"chain{joints}.urdf"
        path.write_text(chain_urdf(joints), encoding="utf-8")
        robots[joints] = Robot.from_urdf(path, "ee")
    for joints, robot in robots.items():
        # The regressor's augmented model had nv = n + l = 4n + 3: its Data, 32 (4n + 3)³
        # bytes, was 4.3 GB at 100 joints.  No model may be larger than the robot itself now.
        assert _pinocchio_sizes(robot) == [joints] * 4
    small, large = (_toolkit_bytes(robots[j], set()) for j in (20, 40))
    # Linear: twice the joints, about twice the bytes (l = 3n + 3 parameters, n joints).
    assert large <= 2.2 * small, (small, large)


def test_a_robot_of_the_largest_allowed_size_fits_in_a_few_hundred_megabytes(
    tmp_path: Path,
) -> None:
    path = tmp_path / "chain.urdf"
    path.write_text(chain_urdf(MAX_JOINTS), encoding="utf-8")
    probe = (
        "import resource, sys\n"
        "from rr_toolkit.model.robot import Robot\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "robot = Robot.from_urdf(sys.argv[1], 'ee')\n"
        "robot.regressor(robot.default_theta, robot.default_theta + 0.1)\n"
        "after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print((after - before) // 1024)\n"  # ru_maxrss is in KiB on Linux
    )
    done = subprocess.run(
        [sys.executable, "-c", probe, str(path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    grown_mb = int(done.stdout)
    # Measured: 143 MB (three Pinocchio Data of 32 MB each, the rest linear); it was 4.3 GB.
    assert grown_mb < 500, grown_mb


def test_waypoint_durations_that_add_up_to_infinity_are_refused() -> None:
    # Each is finite (1e308 s), their sum is not: the path's period would be inf.
    table = {"kind": "waypoints", "points": [[0, 0, 0], [1, 1, 1]], "durations_s": [1e308] * 2}
    with pytest.raises(InvalidInputError, match="add up to inf s"):
        build_trajectory(table)


def test_a_model_built_in_python_over_the_joint_limit_is_refused() -> None:
    model = pin.Model()
    parent = 0
    for i in range(MAX_JOINTS + 1):
        parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3.Identity(), f"j{i}")
    model.addFrame(pin.Frame("ee", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(InvalidInputError, match=f"has {MAX_JOINTS + 1} joints.*MAX_JOINTS"):
        Robot("big", model, "ee", np.zeros(model.nv))


def test_a_scenario_file_with_the_most_waypoints_fits_under_the_size_limit(tmp_path: Path) -> None:
    points = ", ".join(f"[0.3, 0.4, {0.4 - 1e-5 * i:.5f}]" for i in range(MAX_WAYPOINTS))
    durations = ", ".join(["0.002"] * MAX_WAYPOINTS)
    path = tmp_path / "many.toml"
    path.write_text(
        f"[trajectory]\nkind = 'waypoints'\npoints = [{points}]\ndurations_s = [{durations}]\n",
        encoding="utf-8",
    )
    assert path.stat().st_size < MAX_SCENARIO_FILE_BYTES / 2
    trajectory = load_scenario(path).build_trajectory()
    assert isinstance(trajectory, Waypoints) and trajectory.points.shape == (MAX_WAYPOINTS, 3)


def test_the_python_api_refuses_cycle_counts_the_scenarios_refuse() -> None:
    """simulator.cycle_count (SimulationConfig's path) holds the same rule as Scenario."""
    from rr_toolkit.core.errors import InvalidInputError
    from rr_toolkit.loop.simulator import cycle_count

    assert cycle_count(1.0, 1e-3) == 1000
    for duration_s, dt_s, match in (
        (1e308, 1e-308, "over the limit"),
        (float("nan"), 1e-3, "over the limit"),
        (6e-4, 1e-3, "shorter than one control period"),
    ):
        with pytest.raises(InvalidInputError, match=match):
            cycle_count(duration_s, dt_s)
