"""Robot geometry derived from the parameters: bar names, numbering, and rest positions.

This is the single place where the paper's numbering meets the URDF's names, and where the positions of
the pivots C and axles B follow from the parameters. Both the URDF generator and the paper's
formulation read it, so no length is typed twice.

Frames (chassis frame = frame of bar 1, origin at the chassis CM, x forward, y left, z up):

- axle B of wheel w at rest: ``(±wheelbase/2, ±a/2, R - h)``;
- pivot C of its rocker: ``B + BC·(cos α, 0, sin α)`` (trailing arm: C ahead of and above B);
- rocker frame: origin at C, rotated by ``RotY(-α)`` so that its x axis points from B to C; B is at
  ``(-BC, 0, 0)`` and the rocker CM (points 2–5) at ``(-BC/2, 0, 0)``;
- wheel frame: origin at B, rotated back by ``RotY(+α)``, so that at rest it is parallel to the chassis.

B and C lie in the wheel plane ``y = ±a/2``: the joints turn about y, so their lateral place does not
enter the kinematics. What is *drawn* (the URDF's visual and collision shapes) puts the rocker's arm
in a plane outboard of the tyre, ``y = ±(a/2 + urdf_build.arm_offset(p))``, from C to B, and carries
the pivot C to the body's side face with a bracket; see :mod:`robotnik_pin.robot.urdf_build`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robotnik_pin.robot.parameters import RobotParameters

__all__ = [
    "CONTACT_POINTS",
    "GROUND_POINTS",
    "ROCKERS",
    "WHEELS",
    "Corner",
    "corners",
]


@dataclass(frozen=True)
class Corner:
    """One corner of the robot: a rocker, the wheel it carries and that wheel's contact points.

    Attributes:
        name: Short name, ``rr`` (rear-right), ``fr``, ``rl``, ``fl``.
        rocker: Paper number of the rocker bar (2..5).
        wheel: Paper number of the wheel bar (6..9).
        contact: Paper number of the contact point on the tyre (10..13).
        ground: Paper number of the matching point on the ground (14..17).
        letter: The paper's letter of the contact point (A, H, J, N).
        side: +1 for left, -1 for right.
        front: +1 for front, -1 for rear.
        axle: Position of B in the chassis frame at rest (m).
        pivot: Position of C in the chassis frame at rest (m).
    """

    name: str
    rocker: int
    wheel: int
    contact: int
    ground: int
    letter: str
    side: int
    front: int
    axle: np.ndarray
    pivot: np.ndarray

    @property
    def rocker_link(self) -> str:
        """URDF link name of the rocker."""
        return f"rocker_{self.name}"

    @property
    def wheel_link(self) -> str:
        """URDF link name of the wheel."""
        return f"wheel_{self.name}"

    @property
    def rocker_joint(self) -> str:
        """URDF joint name chassis–rocker (revolute y at C)."""
        return f"rocker_{self.name}_joint"

    @property
    def wheel_joint(self) -> str:
        """URDF joint name rocker–wheel (revolute y at B)."""
        return f"wheel_{self.name}_joint"


_LAYOUT = (
    # name, rocker, wheel, contact, ground, letter, side, front
    ("rr", 2, 6, 10, 14, "A", -1, -1),
    ("fr", 3, 7, 11, 15, "H", -1, +1),
    ("rl", 4, 8, 12, 16, "J", +1, -1),
    ("fl", 5, 9, 13, 17, "N", +1, +1),
)

ROCKERS = (2, 3, 4, 5)
WHEELS = (6, 7, 8, 9)
CONTACT_POINTS = (10, 11, 12, 13)
GROUND_POINTS = (14, 15, 16, 17)


def corners(p: RobotParameters) -> tuple[Corner, ...]:
    """The four corners in the paper's order (wheels 6, 7, 8, 9), with rest positions from ``p``."""
    out = []
    for name, rocker, wheel, contact, ground, letter, side, front in _LAYOUT:
        axle = np.array(
            [front * p.wheelbase / 2, side * p.half_track, p.wheel_radius - p.cm_height]
        )
        pivot = axle + p.rocker_length * np.array(
            [np.cos(p.rocker_rest_angle), 0.0, np.sin(p.rocker_rest_angle)]
        )
        out.append(Corner(name, rocker, wheel, contact, ground, letter, side, front, axle, pivot))
    return tuple(out)
