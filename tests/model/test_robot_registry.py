"""The robot registry seen from outside: a third-party robot through a real entry point.

As in ``test_plugins.py`` for solvers, each test writes a tiny installed distribution into
``tmp_path`` — a module, a URDF and a ``<name>-0.1.dist-info/`` with ``METADATA`` and an
``entry_points.txt`` declaring the group ``rr_toolkit.robots`` — and puts ``tmp_path`` on
``sys.path``: what ``pip install`` of a robot package leaves behind.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from distributions import write_distribution

import rr_toolkit
from rr_toolkit.core.errors import RRToolkitError, UnknownNameError
from rr_toolkit.model.registry import ROBOT_ENTRY_POINT_GROUP, load_robot, robot_names
from rr_toolkit.model.robot import Robot

# A planar two-link arm: joint 2 sits 0.3 m along joint 1's x, the tool 0.2 m along joint 2's.
TWO_LINK_URDF = """<?xml version="1.0"?>
<robot name="twolink">
  <link name="base"/>
  <link name="upper"><inertial><mass value="1.0"/><origin xyz="0.15 0 0"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-2" iyz="0" izz="1e-2"/></inertial></link>
  <link name="lower"><inertial><mass value="0.5"/><origin xyz="0.1 0 0"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="2e-3" iyz="0" izz="2e-3"/></inertial></link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="1.5"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="5" velocity="1.5"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="lower"/><child link="tool"/>
    <origin xyz="0.2 0 0"/></joint>
</robot>
"""

TWO_LINK_MODULE = '''
"""A third-party robot: one RobotDefinition next to its URDF."""
from pathlib import Path

from rr_toolkit.model.definition import ParameterSpec, RobotDefinition

TWOLINK = RobotDefinition(
    name="twolink",
    description="planar two-link arm (test plugin)",
    urdf=lambda: Path(__file__).with_name("twolink.urdf"),
    frame="tool",
    default_theta=(0.3, 0.6),
    parameters=(ParameterSpec("l1", "elbow", 0), ParameterSpec("l2", "tool", 0)),
    parameter_sets={"short": (0.25, 0.15)},
)
NOT_A_ROBOT = 42
'''


def install_two_link(root: Path, entry_points: str = "twolink = rr_robot_twolink:TWOLINK") -> None:
    """The two-link robot as an installed distribution in ``root`` (its URDF beside it)."""
    (root / "twolink.urdf").write_text(TWO_LINK_URDF)
    write_distribution(
        root, "rr_robot_twolink", TWO_LINK_MODULE, ROBOT_ENTRY_POINT_GROUP, entry_points
    )


@pytest.fixture
def two_link(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    install_two_link(
        tmp_path,
        "twolink = rr_robot_twolink:TWOLINK\nnumber = rr_robot_twolink:NOT_A_ROBOT\n"
        "renamed = rr_robot_twolink:TWOLINK",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    return "twolink"


def test_builtins_are_registered_through_the_entry_point_table() -> None:
    assert {"jaco2", "kinova", "panda"} <= set(robot_names())
    assert rr_toolkit.robot_names() == robot_names()


def test_plugin_robot_loads_by_name(two_link: str) -> None:
    assert two_link in robot_names()
    robot = load_robot(two_link)
    assert (robot.name, robot.n, robot.l) == ("twolink", 2, 2)
    assert robot.parameter_names == ("l1", "l2")
    np.testing.assert_array_equal(robot.true_parameters, [0.3, 0.2])
    np.testing.assert_array_equal(robot.parameter_set("short"), [0.25, 0.15])
    np.testing.assert_allclose(robot.speed_limits.upper, [1.5, 1.5])
    theta = np.array([0.4, -0.9])
    planar = [
        0.3 * math.cos(theta[0]) + 0.2 * math.cos(theta.sum()),
        0.3 * math.sin(theta[0]) + 0.2 * math.sin(theta.sum()),
        0.0,
    ]
    # Two rotations and two translations in double precision on O(1) values.
    np.testing.assert_allclose(robot.position(theta), planar, atol=1e-12, rtol=0)
    np.testing.assert_allclose(
        robot.dynamics_model(robot.true_parameters).effort_limits_Nm, [10.0, 5.0]
    )


def test_plugin_robot_disappears_with_its_distribution() -> None:
    assert "twolink" not in robot_names()


def test_entry_point_holding_something_else_is_named(two_link: str) -> None:
    with pytest.raises(RRToolkitError, match="'number'.*int, not a RobotDefinition"):
        load_robot("number")
    with pytest.raises(RRToolkitError, match="'renamed'.*'twolink'"):
        load_robot("renamed")


def test_broken_robot_raises_naming_its_entry_point(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source = 'raise ImportError("rr_robot_broken: its URDF package is missing")\n'
    entry = "broken = rr_robot_broken:R"
    write_distribution(tmp_path, "rr_robot_broken", source, ROBOT_ENTRY_POINT_GROUP, entry)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "broken" in robot_names()  # known, not silently dropped
    with pytest.raises(
        RRToolkitError, match="'broken'.*rr_robot_broken:R.*URDF package is missing"
    ):
        load_robot("broken")


def test_unknown_robot_lists_the_registered_ones(two_link: str) -> None:
    listed = ", ".join(robot_names())
    assert "twolink" in listed
    with pytest.raises(UnknownNameError, match=f"unknown robot 'ur5'; valid robots are: {listed}$"):
        load_robot("ur5")


def test_repr_names_the_robot_and_its_sizes() -> None:
    assert repr(load_robot("jaco2")) == "Robot('jaco2', n=6, m=3, l=6, frame='end_effector')"


def test_from_urdf_still_builds_a_robot_without_the_registry(tmp_path: Path) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(TWO_LINK_URDF)
    robot = Robot.from_urdf(path, "tool")
    assert robot.name == "arm"
    assert robot.n == 2
    assert robot.l == 9  # two joint placements and the tool frame offset, three axes each
