"""URDF texts the tests of several layers build robots from (shared, so no test imports another)."""

from __future__ import annotations


def chain_urdf(joints: int) -> str:
    """A serial chain of ``joints`` revolute joints 0.1 m apart (z and y axes alternating)."""
    parts = ['<?xml version="1.0"?>', '<robot name="chain">', '<link name="base"/>']
    inertia = '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>'
    for i in range(joints):
        parent = "base" if i == 0 else f"l{i - 1}"
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        parts += [
            f'<link name="l{i}"><inertial><mass value="1"/>{inertia}</inertial></link>',
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
            '<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>',
        ]
    parts += [
        '<link name="ee"/>',
        f'<joint name="ee_joint" type="fixed"><parent link="l{joints - 1}"/><child link="ee"/>'
        '<origin xyz="0 0 0.1"/></joint>',
        "</robot>",
    ]
    return "\n".join(parts)
