"""Kinova JACO2 j2n6s300 (non-spherical 60° wrist) from its classic DH table.

The table is the one of SPEC §2 (Kinova's JACO v1 DH sheet, used by the chapter's Table 2.1),
classic convention ``T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``, lengths in metres.  A DH row maps
onto a URDF joint exactly: joint ``i+1``'s origin relative to joint ``i`` is
``xyz = (a_i, 0, d_i)``, ``rpy = (α_i, 0, 0)``; joint 1 sits at the base and the end-effector
frame sits at ``(a_6, 0, d_6)``, ``rpy = (α_6, 0, 0)`` on joint 6.  The chapter's six uncertain
lengths ``[d1, a2, d3, d4, d5, d6]`` are therefore six joint-placement translation components.

Masses, inertias and torque limits (for the dynamic plant, :mod:`rr_toolkit.loop.plant`) come from
example-robot-data's ``kinova.urdf`` (Kinova's figures for the JACO2 j2s6s200, the same
actuators and links with a spherical wrist), mapped link by link onto the DH links: see
:data:`LINK_INERTIAS`.  They change no kinematics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "CHAPTER_TRAJECTORIES",
    "SQUARE_CORNERS",
    "DH_TABLE",
    "DHRow",
    "FIRMWARE_LENGTHS",
    "LINK_INERTIAS",
    "LinkInertia",
    "NOMINAL_LENGTHS",
    "PARAMETER_LABELS",
    "SPEED_LIMIT_RAD_S",
    "TRUE_LENGTHS",
    "urdf_text",
]


@dataclass(frozen=True)
class DHRow:
    """One classic DH row: ``a`` [m], ``alpha`` [rad], ``d`` [m]."""

    a: float
    alpha: float
    d: float


#: SPEC §2 table (rows i = 1..6).
DH_TABLE: tuple[DHRow, ...] = (
    DHRow(0.0, math.pi / 2, 0.2755),
    DHRow(0.41, math.pi, 0.0),
    DHRow(0.0, math.pi / 2, -0.0098),
    DHRow(0.0, math.pi / 3, -0.2502),
    DHRow(0.0, math.pi / 3, -0.0858),
    DHRow(0.0, math.pi, -0.2116),
)

#: Labels of the chapter's parameter vector a = [d1, a2, d3, d4, d5, d6].
PARAMETER_LABELS: tuple[str, ...] = ("d1", "a2", "d3", "d4", "d5", "d6")

#: True values: the DH lengths above [m].
TRUE_LENGTHS: tuple[float, ...] = (0.2755, 0.41, -0.0098, -0.2502, -0.0858, -0.2116)

#: The chapter's nominal estimate â(0) = a⁰ [m] (Sect. 2.4.1).
NOMINAL_LENGTHS: tuple[float, ...] = (0.25, 0.2, 0.0, -0.2, -0.1, -0.2)

#: JACO2 firmware values (SPEC §2): d4, d5, d6 differ in the last digits [m].
FIRMWARE_LENGTHS: tuple[float, ...] = (0.2755, 0.41, -0.0098, -0.2501, -0.0856, -0.2028)

#: The chapter's speed box Ω = [-2, 2]⁶ rad/s, written into the URDF as each joint's velocity
#: limit.  (Kinova's own j2n6s300 description has 0.63/0.84 rad/s, far below it.)
SPEED_LIMIT_RAD_S = 2.0


@dataclass(frozen=True)
class LinkInertia:
    """Rigid-body data of one DH link, expressed in that link's URDF frame (z = its joint axis).

    ``com_m``: centre of mass [m]; ``principal_kg_m2``: (Ixx, Iyy, Izz) about the centre of mass
    along the link frame's axes [kg·m²]; ``effort_Nm``: the joint's torque limit [N·m].
    """

    mass_kg: float
    com_m: tuple[float, float, float]
    principal_kg_m2: tuple[float, float, float]
    effort_Nm: float


#: Link i of the DH model gets link ``j2s6s200_link_i`` of example-robot-data's kinova.urdf
#: (mass, principal inertias, the effort limit of joint i).  The source's inertias are diagonal
#: in its link frames, whose z is also the joint axis; the axes are permuted so that the link's
#: long axis (smallest moment) points where the DH link runs.  Centres of mass sit on the link's
#: centre line at the source's distance from the joint, with the j2n6s300's lengths where its
#: 60° wrist differs (Kinova's D3 = 0.2073, D4 = D5 = 0.0741, D6 = 0.16 m, which give the
#: firmware d4, d5, d6 above); lateral offsets of 2-3 mm and link 2's 1 cm along its joint axis
#: (their directions are not fixed by the source's frames) are dropped.
LINK_INERTIAS: tuple[LinkInertia, ...] = (
    # Shoulder: source COM 0.0605 m beyond joint 1's actuator, which is 0.15675 m above the base.
    LinkInertia(0.7477, (0.0, 0.0, 0.21725), (0.00152031725204, 0.00152031725204, 0.00059816), 40),
    # Arm: source COM 0.2065 m along the 0.41 m arm (source -y = DH +x; Ixx and Iyy swap).
    LinkInertia(0.99, (0.2065, 0.0, 0.0), (0.000792, 0.010502207991, 0.010502207991), 80),
    # Forearm: the source's link frame is the DH one (forearm along +y, joint 4 at -z).
    LinkInertia(
        0.6763, (0.0, 0.081, -0.0086), (0.00142022431908, 0.000304335, 0.00142022431908), 40
    ),
    # Wrist 1: DH origin at the elbow; source COM 52 % along the wrist segment past D3:
    # -(D3 + 0.52 D4).
    LinkInertia(0.463, (0.0, 0.0, -0.2460), (0.0004321316048, 0.0004321316048, 9.26e-05), 20),
    # Wrist 2: source COM 48 % along its segment (source +y = DH -z; Iyy and Izz swap):
    # -0.48 |d5|.
    LinkInertia(0.463, (0.0, 0.0, -0.0411), (0.0004321316048, 0.0004321316048, 9.26e-05), 20),
    # Wrist 3 + hand: source COM 0.06 m past joint 6's actuator, at d6(firmware) + D6 = -0.0428.
    LinkInertia(0.99, (0.0, 0.0, -0.1028), (0.0003453236187, 0.0003453236187, 0.0005816), 20),
)


def _fmt(value: float) -> str:
    return repr(float(value))


def urdf_text() -> str:
    """Return the URDF of the DH model (continuous joints: the chapter sets no angle limits).

    Each link carries its :data:`LINK_INERTIAS` entry and each joint its effort limit.
    """
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by robots/generate_jaco2_urdf.py from the DH table and link inertias in"
        " robots/jaco2.py (inertias: example-robot-data kinova.urdf, Kinova's JACO2 figures)."
        " Do not edit by hand. -->",
        '<robot name="jaco2_j2n6s300_dh">',
        '  <link name="base_link"/>',
    ]
    parent = "base_link"
    # Joint 1 sits at the base; joint i+1 sits at (a_i, 0, d_i), rpy (alpha_i, 0, 0) on joint i.
    origins = [(0.0, 0.0, 0.0)] + [(row.a, row.d, row.alpha) for row in DH_TABLE[:-1]]
    for i, ((a, d, alpha), body) in enumerate(zip(origins, LINK_INERTIAS, strict=True), start=1):
        link = f"link_{i}"
        ixx, iyy, izz = (_fmt(v) for v in body.principal_kg_m2)
        lines += [
            f'  <link name="{link}">',
            "    <inertial>",
            f'      <origin xyz="{" ".join(_fmt(c) for c in body.com_m)}" rpy="0 0 0"/>',
            f'      <mass value="{_fmt(body.mass_kg)}"/>',
            f'      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>',
            "    </inertial>",
            "  </link>",
            f'  <joint name="joint_{i}" type="continuous">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{link}"/>',
            f'    <origin xyz="{_fmt(a)} 0 {_fmt(d)}" rpy="{_fmt(alpha)} 0 0"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit effort="{_fmt(body.effort_Nm)}" velocity="{_fmt(SPEED_LIMIT_RAD_S)}"/>',
            "  </joint>",
        ]
        parent = link
    last = DH_TABLE[-1]
    lines += [
        '  <link name="end_effector"/>',
        '  <joint name="end_effector_joint" type="fixed">',
        f'    <parent link="{parent}"/>',
        '    <child link="end_effector"/>',
        f'    <origin xyz="{_fmt(last.a)} 0 {_fmt(last.d)}" rpy="{_fmt(last.alpha)} 0 0"/>',
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(lines)


#: Corners of the chapter's square (Sect. 2.4.4) [m].
SQUARE_CORNERS = ((0.3, 0.4, 0.4), (0.4, 0.3, 0.4), (0.3, 0.2, 0.2), (0.2, 0.3, 0.3))

#: The chapter's Sect. 2.4 paths on the JACO2, as trajectory tables [m, rad/s, s]: the
#: registered ``jaco2`` carries them as its own ``scenario_trajectories`` (robots/__init__.py),
#: so the built-in ``regulation``, ``circle`` and ``square`` run exactly these on it.
CHAPTER_TRAJECTORIES: dict[str, dict[str, Any]] = {
    "regulation": {"kind": "fixed", "point": [0.3, 0.4, 0.4]},
    "circle": {
        "kind": "circle",
        "center": [0.3, 0.3, 0.3],
        "radius_m": 0.1732,
        "omega_rad_s": 0.5,
        "tilt_rad": math.pi / 4,
    },
    "square": {"kind": "square", "period_s": 12.56},
}
