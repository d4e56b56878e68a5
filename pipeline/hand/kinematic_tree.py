"""MANO's kinematic tree: joint order, parents and the five fingertips.

The 16 MANO joints are: 0 wrist; 1-3 index; 4-6 middle; 7-9 pinky; 10-12 ring; 13-15
thumb (each finger base to tip). Our 21 joints append the fingertips in the order thumb,
index, middle, ring, pinky (joints 16-20).
"""

from __future__ import annotations

NUM_MANO_JOINTS = 16
NUM_JOINTS = 21

PARENTS_16 = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
TIP_ORDER = ("thumb", "index", "middle", "ring", "pinky")
TIP_PARENTS = (15, 3, 6, 12, 9)
PARENTS_21 = PARENTS_16 + TIP_PARENTS

# smplx's fingertip vertex ids on the official MANO mesh (used by GEARS), in TIP_ORDER.
SMPLX_TIP_VERTEX_IDS = (744, 320, 443, 554, 671)

JOINT_NAMES = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
    "thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip",
)

# finger name -> its joints base to tip, tip included (21-joint indices)
FINGER_CHAINS = {
    "thumb": (13, 14, 15, 16),
    "index": (1, 2, 3, 17),
    "middle": (4, 5, 6, 18),
    "ring": (10, 11, 12, 19),
    "pinky": (7, 8, 9, 20),
}


def child_of(joint: int) -> int:
    """The single child of a non-wrist, non-tip joint (1..15) in the 21-joint tree."""
    children = [k for k, p in enumerate(PARENTS_21) if p == joint]
    if len(children) != 1:
        raise ValueError(f"joint {joint} has {len(children)} children")
    return children[0]


CHILD_21 = tuple(child_of(k) for k in range(1, NUM_MANO_JOINTS))  # children of joints 1..15
