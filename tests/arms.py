"""A small arm for the tests, written once: four revolute joints (z, y, y, x axes) on offsets along
z, as URDF text, with its parameters for the tests' own forward kinematics."""

from __future__ import annotations

#: (axis, offset along the parent's z [m], (lower, upper) [rad]) per joint
FOUR_JOINTS = [((0, 0, 1), 0.1, (-2.9, 2.9)), ((0, 1, 0), 0.2, (-2.0, 2.0)), ((0, 1, 0), 0.3, (-2.5, 2.5)), ((1, 0, 0), 0.25, (-3.0, 3.0))]


def four_joint_urdf(last_link_collision: str = "", declaration: bool = False) -> str:
    """The arm's URDF: links base, l1..l4; ``last_link_collision`` the inner XML of l4 (e.g. a
    ``<collision>``); ``declaration``: start with an XML declaration."""
    links = '<link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/>' + f'<link name="l4">{last_link_collision}</link>'
    joints = "".join(
        f'<joint name="j{i + 1}" type="revolute"><parent link="{"base" if i == 0 else f"l{i}"}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 {off}"/><axis xyz="{" ".join(map(str, axis))}"/>'
        f'<limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/></joint>\n'
        for i, (axis, off, (lo, hi)) in enumerate(FOUR_JOINTS)
    )
    return ('<?xml version="1.0"?>\n' if declaration else "") + f'<robot name="r4">\n{links}\n{joints}</robot>'
