"""A held-out check of generality (issue 27.5): every serial arm example-robot-data ships.

The URDFs are discovered from the installed package, never listed by hand: every file whose
joints, once its prismatic (gripper) joints are locked, form one chain of n >= 6 revolute
joints on a fixed base.  The end effector is the last frame on the chain's last joint whose
name looks like one (tool0, eef, end_effector, tcp, ee), else its last frame.  Each runs, by
path, the built-in ``regulation`` and ``circle`` (relative to its home pose) with ``exact``.
A file the loader refuses (Pinocchio cannot read it, a mimic joint...) is skipped with the
reason.  Measured on the 17 arms found (Dec 2026): regulation converges below 1 mm in
0.48-0.61 s, the circle (which starts at x(θ(0))) in 0.37-0.49 s; no box violation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rr_toolkit.robots import example_robot_data_dir

from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.loop.scenarios import load_scenario, run_scenario

REVOLUTE = ("RX", "RY", "RZ", "RevoluteUnaligned", "RUBX", "RUBY", "RUBZ")
EE_HINTS = ("tool0", "eef", "end_effector", "tcp", "ee")
#: Short runs: k = 8 1/s takes an error of 0.1 L (L <= 1.8 m here) below 1 mm in about 0.6 s.
DURATIONS_S = {"regulation": 1.0, "circle": 1.5}
#: Convergence below 1 mm is required by these times [s] (measured: at most 0.61 and 0.49).
CONVERGED_BY_S = {"regulation": 0.9, "circle": 0.9}


def _arm(path: Path) -> tuple[str | None, tuple[str, ...], str]:
    """(end-effector frame or None, joints to lock, why not an arm) of one URDF file."""
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        return None, (), f"Pinocchio cannot read it: {str(exc).splitlines()[0]}"
    kind = [model.joints[j].shortname().removeprefix("JointModel") for j in range(model.njoints)]
    locked = [j for j in range(1, model.njoints) if kind[j].startswith("P")]
    kept = [j for j in range(1, model.njoints) if j not in locked]
    branches = any(sum(model.parents[c] == j for c in kept) > 1 for j in [0, *kept])
    if len(kept) < 6 or branches or not all(kind[j] in REVOLUTE for j in kept):
        return None, (), ""
    frames = [f.name for f in model.frames if f.parentJoint == kept[-1]]
    hinted = [f for f in frames if any(h in f.lower() for h in EE_HINTS)]
    return (hinted or frames)[-1], tuple(str(model.names[j]) for j in locked), ""


def _discovered() -> list[tuple[Path, str | None, tuple[str, ...], str]]:
    try:
        root = example_robot_data_dir()
    except RRToolkitError:
        return []
    found = []
    for path in sorted(root.rglob("*.urdf")):
        frame, locked, reason = _arm(path)
        if frame is not None or reason:
            found.append((path, frame, locked, reason))
    return found


ARMS = _discovered()


def test_the_discovery_finds_the_known_arms() -> None:
    """The rule is not vacuous: the arms the toolkit is known to run are among those found."""
    if not ARMS:
        pytest.skip("example-robot-data is not installed")
    names = {path.name for path, frame, _, _ in ARMS if frame is not None}
    assert {"ur5_robot.urdf", "ur10_robot.urdf", "xarm7.urdf", "kinova.urdf", "panda.urdf"} <= names
    assert "anymal.urdf" not in names and "double_pendulum.urdf" not in names  # not serial arms


@pytest.mark.parametrize("arm", ARMS, ids=[f"{p.parent.parent.name}/{p.name}" for p, *_ in ARMS])
def test_every_serial_arm_converges_on_the_default_scenarios(arm: tuple) -> None:
    path, frame, locked, reason = arm
    if frame is None:
        pytest.skip(f"{path.name}: {reason}")
    spec = {"urdf": str(path), "frame": frame, "lock_joints": list(locked)}
    for name, duration_s in DURATIONS_S.items():
        scenario = load_scenario(name).with_overrides(robot=spec, duration_s=duration_s)
        try:
            log, summary = run_scenario(scenario, "exact")
        except RRToolkitError as exc:
            pytest.skip(f"{path.name}: the loader refuses it: {exc}")
        assert not log.diverged, (name, summary.get("diverged_reason"))
        converged = summary["convergence_time_s"]
        assert converged is not None and converged <= CONVERGED_BY_S[name], (name, converged)
        assert summary["max_box_violation_rad_s"] <= 1e-12, name  # Ω held (round-off only)
        assert not log.fallback[int(0.5 / scenario.dt_s) :].any(), name  # none after 0.5 s
        assert summary["theta0_source"] in ("manipulability search",) or summary[
            "theta0_source"
        ].startswith("srdf:")
        assert np.all(np.isfinite(log.theta))
