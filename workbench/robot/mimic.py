"""Mimic joints of a URDF (e.g. the IRB 6640's balancer following joint 2): what pinocchio is given
(the joints made fixed) and what the robot model adds back (each moved link's rotation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MimicLink:
    """A link moved by a mimic joint (URDF ``<mimic>``), e.g. a balancer following joint 2.

    Its pose is ``parent frame @ origin @ Rot(axis, multiplier * q[source] + offset)``; pinocchio
    sees the joint as fixed (the arm keeps its 6 joints) and :meth:`RobotModel.frame_poses_many`
    adds the rotation.

    Attributes:
        link: the moved link's name.
        source: index of the joint it follows in the joint vector.
        multiplier, offset: of the URDF ``<mimic>`` element (offset in rad).
        axis: (3,) unit axis in the joint frame.
    """

    link: str
    source: int
    multiplier: float
    offset: float
    axis: tuple[float, float, float]


def strip_mimic(text: str) -> tuple[str, list[tuple[str, str, float, float, tuple[float, float, float]]]]:
    """The URDF text with every mimic joint made fixed, and (child link, followed joint name,
    multiplier, offset, axis) per mimic joint."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(text)
    mimics = []
    for j in root.findall("joint"):
        m = j.find("mimic")
        if m is None:
            continue
        axis_el = j.find("axis")
        axis = np.array([float(x) for x in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
        axis = axis / np.linalg.norm(axis)
        mimics.append(
            (
                j.find("child").get("link"),
                m.get("joint"),
                float(m.get("multiplier", 1.0)),
                float(m.get("offset", 0.0)),
                tuple(float(a) for a in axis),
            )
        )
        j.set("type", "fixed")
        for tag in ("mimic", "axis", "limit"):
            for el in j.findall(tag):
                j.remove(el)
    return ET.tostring(root, encoding="unicode"), mimics
