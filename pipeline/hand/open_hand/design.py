"""The open hand's anatomy: bone layout, lengths and radii of an adult right hand.

Frame (MANO's): the flat right hand with fingers along -x, the palm facing -y, the thumb
on the +z side; the wrist joint at the origin. Metres. Dimensions follow adult
anthropometry (hand length ~0.185 m wrist joint to middle tip, palm breadth ~0.08 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Digit:
    """One digit as a chain of tapered capsules.

    base: (3,) first joint (MCP for fingers, CMC for the thumb); directions: (3,3) unit
    direction of each of the three bones; lengths: (3,) bone lengths, the last one from the
    distal joint to the fingertip surface; radii: (4,) radius at the three joints and at the tip.
    joints: the 21-joint indices of the three joints and the tip.
    """

    name: str
    joints: tuple[int, int, int, int]
    base: np.ndarray
    directions: np.ndarray
    lengths: np.ndarray
    radii: np.ndarray

    def joint_positions(self) -> np.ndarray:
        """(4,3): the three joints and the fingertip surface point."""
        pts = [self.base]
        for d, length in zip(self.directions, self.lengths):
            pts.append(pts[-1] + d * length)
        return np.stack(pts)

    def capsule_ends(self) -> np.ndarray:
        """(4,3): axis points of the capsule chain; the last is the tip sphere's centre."""
        pts = self.joint_positions().copy()
        pts[3] = pts[3] - self.directions[2] * self.radii[3]
        return pts


def _direction(angle_deg: float, elevation: float = 0.0) -> np.ndarray:
    """Unit vector along -x, turned by ``angle_deg`` toward +z, tilted by ``elevation`` in y."""
    a = np.deg2rad(angle_deg)
    v = np.array([-np.cos(a), elevation, np.sin(a)])
    return v / np.linalg.norm(v)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _finger(name, joints, base, angle, lengths, radii) -> Digit:
    d = _direction(angle)
    return Digit(name, joints, np.asarray(base, float), np.stack([d, d, d]),
                 np.asarray(lengths, float), np.asarray(radii, float))


def default_digits() -> dict[str, Digit]:
    """The five digits of the rest pose (flat hand, fingers slightly spread, thumb abducted)."""
    return {
        "index": _finger("index", (1, 2, 3, 17), (-0.086, 0.0, 0.026), 6.0,
                         (0.041, 0.025, 0.022), (0.0090, 0.0082, 0.0074, 0.0068)),
        "middle": _finger("middle", (4, 5, 6, 18), (-0.090, 0.0, 0.0045), 1.0,
                          (0.045, 0.029, 0.023), (0.0093, 0.0085, 0.0077, 0.0070)),
        "ring": _finger("ring", (10, 11, 12, 19), (-0.085, 0.0, -0.0155), -4.0,
                        (0.042, 0.027, 0.022), (0.0088, 0.0080, 0.0072, 0.0066)),
        "pinky": _finger("pinky", (7, 8, 9, 20), (-0.076, 0.0, -0.0335), -10.0,
                         (0.033, 0.020, 0.020), (0.0078, 0.0070, 0.0064, 0.0058)),
        "thumb": Digit("thumb", (13, 14, 15, 16), np.array([-0.020, -0.008, 0.020]),
                       np.stack([_unit([-0.62, -0.30, 0.72]), _unit([-0.72, -0.30, 0.62]),
                                 _unit([-0.80, -0.28, 0.53])]),
                       np.array([0.042, 0.032, 0.027]), np.array([0.0125, 0.0105, 0.0095, 0.0085])),
    }


@dataclass(frozen=True)
class PalmDesign:
    """The palm as a rounded slab over a polygon in the xz plane, plus soft-tissue blobs.

    outline: (P,2) polygon (x, z), counter-clockwise; half_thickness and rounding in metres;
    blobs: (centre (3,), radii (3,)) ellipsoids (wrist, thenar, hypothenar).
    """

    outline: np.ndarray
    half_thickness: float
    rounding: float
    blobs: tuple[tuple[np.ndarray, np.ndarray], ...]


def default_palm() -> PalmDesign:
    outline = np.array([
        (0.014, -0.027), (0.014, 0.023), (-0.010, 0.036), (-0.045, 0.038), (-0.080, 0.033),
        (-0.089, 0.020), (-0.092, 0.005), (-0.088, -0.016), (-0.079, -0.035), (-0.060, -0.042),
        (-0.025, -0.039),
    ])
    blobs = (
        (np.array([0.006, 0.001, -0.002]), np.array([0.020, 0.018, 0.030])),    # wrist
        (np.array([-0.030, -0.009, 0.020]), np.array([0.027, 0.011, 0.017])),  # thenar
        (np.array([-0.040, -0.006, -0.029]), np.array([0.030, 0.009, 0.011])),  # hypothenar
    )
    return PalmDesign(outline, half_thickness=0.0125, rounding=0.009, blobs=blobs)


def rest_joints(digits: dict[str, Digit]) -> np.ndarray:
    """(21,3) rest joints: wrist at the origin, each digit's joints and its fingertip."""
    joints = np.zeros((21, 3))
    for digit in digits.values():
        joints[list(digit.joints)] = digit.joint_positions()
    return joints
