"""Reading a URDF file into Pinocchio, its XML checked first for what Pinocchio reads wrong.

:func:`read_urdf` is the one way a URDF becomes a Pinocchio model here: the file's size, its
XML (:func:`check_urdf`), then Pinocchio, then the locked joints.  Pinocchio (through urdfdom)
turns a ``<mimic>`` joint into an independent joint, keeps a joint axis of length zero, accepts
limits with ``lower > upper``, and prints lines of its own on stderr for a malformed number or a
nameless ``<robot>`` before it raises.  :func:`check_urdf` refuses each of these with one message
naming the joint (or attribute) and the file, and a model over the size limits of
:mod:`rr_toolkit.core.limits`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pinocchio as pin

from rr_toolkit.core.errors import InvalidInputError, ModelFileError, UnknownNameError
from rr_toolkit.core.limits import MAX_JOINTS, MAX_PLACEMENT_M, MAX_URDF_BYTES

__all__ = ["check_urdf", "read_urdf"]


def read_urdf(path: Path, locked_joints: tuple[str, ...]) -> pin.Model:
    """The Pinocchio model of a URDF file, checked first (:func:`check_urdf`).

    ``locked_joints`` are held at their neutral value (a reduced model).
    """
    if not path.is_file():
        raise ModelFileError(f"URDF file not found: {path}")
    size = path.stat().st_size
    if size > MAX_URDF_BYTES:
        raise InvalidInputError(
            f"URDF file {path} has {size} bytes, over the limit of {MAX_URDF_BYTES} "
            "(rr_toolkit.core.limits.MAX_URDF_BYTES)"
        )
    try:
        tree = ElementTree.parse(path)
    except ElementTree.ParseError as exc:
        raise ModelFileError(f"URDF file {path} is not well-formed XML: {exc}") from exc
    check_urdf(tree.getroot(), path, locked_joints)
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        raise ModelFileError(f"Pinocchio cannot read URDF {path}: {exc}") from exc
    if len(set(locked_joints)) != len(locked_joints):
        twice = next(j for j in locked_joints if locked_joints.count(j) > 1)
        raise InvalidInputError(f"joint {twice!r} is locked twice (lock_joints of {path})")
    if locked_joints:
        names = list(model.names)
        missing = [j for j in locked_joints if j not in names]
        if missing:
            raise UnknownNameError("joint", missing[0], names[1:])
        ids = [model.getJointId(j) for j in locked_joints]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


def check_urdf(root: ElementTree.Element, path: Path, locked_joints: tuple[str, ...]) -> None:
    """Refuse a URDF (its parsed root) that Pinocchio would read wrong or that is too large.

    Raises:
        ModelFileError: the root is not ``<robot name="...">``.
        InvalidInputError: a malformed number, a far-off, zero-axis, inverted-limit or
            unlocked mimic joint, more than :data:`~rr_toolkit.core.limits.MAX_JOINTS` joints.
    """
    if root.tag != "robot" or not root.get("name"):  # else urdfdom prints lines of its own
        raise ModelFileError(
            f'{path} is not a URDF: its root element must be <robot name="...">, got '
            f"<{root.tag}{' name=...' if root.get('name') else ''}>"
        )
    _check_urdf_numbers(root, path)
    _check_urdf_joints(root, path, locked_joints)


#: URDF joint types that move (``fixed`` joints do not count as joints of the model).
_MOVABLE = ("revolute", "continuous", "prismatic", "floating", "planar")


def _urdf_numbers(text: str | None, count: int, what: str) -> list[float]:
    """``count`` finite numbers from a URDF attribute, or InvalidInputError naming ``what``."""
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        wanted = "a finite number" if count == 1 else f"{count} finite numbers"
        raise InvalidInputError(f"{what} must be {wanted}, got {text!r}")
    return values


#: URDF element -> its numeric attributes and how many numbers each holds (urdfdom would print
#: several lines of its own on a malformed one before Pinocchio raises).
_URDF_NUMBERS = {
    "origin": {"xyz": 3, "rpy": 3},
    "axis": {"xyz": 3},
    "mass": {"value": 1},
    "inertia": {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    "limit": {k: 1 for k in ("lower", "upper", "velocity", "effort")},
    "dynamics": {"damping": 1, "friction": 1},
    "mimic": {"multiplier": 1, "offset": 1},
}


def _check_urdf_numbers(root: ElementTree.Element, path: Path) -> None:
    """Refuse a numeric URDF attribute that is not finite numbers, and a far-off joint.

    The attributes are those of :data:`_URDF_NUMBERS` (what kinematics and dynamics read); no
    joint may sit farther than :data:`~rr_toolkit.core.limits.MAX_PLACEMENT_M` from its parent.
    """
    for tag, attributes in _URDF_NUMBERS.items():
        for element in root.iter(tag):
            for attribute, count in attributes.items():
                text = element.get(attribute)
                if text is not None:
                    _urdf_numbers(text, count, f"<{tag} {attribute}> in {path}")
    for joint in root.iter("joint"):
        origin = joint.find("origin")
        if joint.get("type") and origin is not None:
            xyz = _urdf_numbers(origin.get("xyz", "0 0 0"), 3, f"<origin xyz> in {path}")
            if max(abs(v) for v in xyz) > MAX_PLACEMENT_M:
                raise InvalidInputError(
                    f"joint {joint.get('name', '?')!r} of {path} sits {origin.get('xyz')} m from "
                    f"its parent, beyond {MAX_PLACEMENT_M:g} m "
                    "(rr_toolkit.core.limits.MAX_PLACEMENT_M)"
                )


def _check_urdf_joints(root: ElementTree.Element, path: Path, locked: tuple[str, ...]) -> None:
    """Refuse what Pinocchio would read silently wrong, and a model over the joint cap.

    A joint axis of length zero (Pinocchio keeps it: the joint would not move), limits with
    ``lower > upper``, a ``<mimic>`` joint (Pinocchio would make it an independent joint:
    its coupling is not honoured, so it must be locked, with the joint it copies), and more
    movable joints than :data:`~rr_toolkit.core.limits.MAX_JOINTS` once the locked ones are held.
    """
    movable = 0
    for joint in root.iter("joint"):
        name = joint.get("name", "?")
        kind = joint.get("type", "")
        if kind not in _MOVABLE:
            continue
        movable += 1
        where = f"joint {name!r} of {path}"
        axis = joint.find("axis")
        if kind in ("revolute", "continuous", "prismatic") and axis is not None:
            xyz = _urdf_numbers(axis.get("xyz", "1 0 0"), 3, f"the axis of {where}")
            if math.hypot(*xyz) == 0.0:
                raise InvalidInputError(f"the axis of {where} is 0 0 0: a joint needs a direction")
        limit = joint.find("limit")
        if kind in ("revolute", "prismatic") and limit is not None:
            lower = _urdf_numbers(limit.get("lower", "0"), 1, f"the lower limit of {where}")[0]
            upper = _urdf_numbers(limit.get("upper", "0"), 1, f"the upper limit of {where}")[0]
            if lower > upper:
                raise InvalidInputError(
                    f"{where} has lower limit {lower:g} > upper limit {upper:g}"
                )
        mimic = joint.find("mimic")
        if mimic is not None:
            master = mimic.get("joint", "?")
            if name not in locked or master not in locked:
                raise InvalidInputError(
                    f"{where} mimics joint {master!r}: rr-toolkit does not model the coupling; "
                    f"lock both (lock_joints = [{name!r}, {master!r}], --lock-joint on the "
                    "command line)"
                )
    joints = movable - len(set(locked))
    if joints > MAX_JOINTS:
        raise InvalidInputError(
            f"URDF {path} has {joints} movable joints (after lock_joints), over the limit of "
            f"{MAX_JOINTS} (rr_toolkit.core.limits.MAX_JOINTS)"
        )
