"""The open hand's ten shape components, each an anatomical measurement.

Component k is a smooth displacement field D_k (metres per unit beta): a vertex moves by
``sum_g W_g(v) D_k^g(v)``, where W_g are the skinning weights summed per group (palm,
thumb, index, middle, ring, pinky) and D_k^g is an affine field of that group. Because the
joint regressor is an affine combination of the vertices around each joint, the joints
move exactly as the surface around them. With beta ~ N(0, 1) one unit is about one
standard deviation of adult hands.
"""

from __future__ import annotations

import numpy as np

from pipeline.hand.open_hand.design import Digit

GROUPS = ("palm", "thumb", "index", "middle", "ring", "pinky")
FINGERS = ("index", "middle", "ring", "pinky")

SHAPE_COMPONENTS = (
    "overall size",          # 0: uniform scale about the wrist, 6 % per unit
    "palm width",            # 1: palm breadth 7 %, fingers carried along
    "finger length",         # 2: the four fingers 7 % longer from their knuckles
    "palm thickness",        # 3: dorsal-palmar 10 %
    "thumb length",          # 4: thumb 8 % longer from its CMC joint
    "palm length",           # 5: wrist-to-knuckle 7 %, digits carried along
    "digit thickness",       # 6: digit girth 8 %
    "finger spread",         # 7: rest-pose splay of the fingers (about 1-5 degrees)
    "index-to-ring ratio",   # 8: index 5 % longer, ring 5 % shorter
    "little finger length",  # 9: pinky 10 % longer
)

_SPREAD_RAD = {"index": 0.07, "middle": 0.015, "ring": -0.035, "pinky": -0.08}


def group_weights(weights: np.ndarray, digits: dict[str, Digit]) -> np.ndarray:
    """(V,6) skinning weights (V,16) summed per group, in GROUPS order."""
    cols = [weights[:, 0]] + [weights[:, list(digits[g].joints[:3])].sum(1) for g in GROUPS[1:]]
    return np.stack(cols, 1)


def _axis_projection(p: np.ndarray, digit: Digit) -> np.ndarray:
    """(N,3) nearest point on the digit's bone polyline (joints and tip)."""
    pts = digit.joint_positions()
    best = None
    best_d = None
    for a, b in zip(pts[:-1], pts[1:]):
        ab = b - a
        t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
        q = a + t[:, None] * ab
        d = np.linalg.norm(p - q, axis=1)
        if best is None:
            best, best_d = q, d
        else:
            closer = d < best_d
            best = np.where(closer[:, None], q, best)
            best_d = np.minimum(d, best_d)
    return best


def shape_displacements(p: np.ndarray, groups: np.ndarray, digits: dict[str, Digit]) -> np.ndarray:
    """Displacement of points p (N,3) with group weights (N,6) per unit of each component.

    Returns (N,3,10): the ``shapedirs`` layout.
    """
    n = len(p)
    out = np.zeros((n, 3, len(SHAPE_COMPONENTS)))
    ex, ey, ez = np.eye(3)
    per_group = {g: np.zeros((n, 3, len(SHAPE_COMPONENTS))) for g in GROUPS}

    pg = per_group["palm"]
    pg[:, :, 0] = 0.06 * p
    pg[:, :, 1] = 0.07 * p[:, 2:3] * ez
    pg[:, :, 3] = 0.10 * p[:, 1:2] * ey
    pg[:, :, 5] = 0.07 * np.minimum(p[:, 0:1], 0.0) * ex

    for g in GROUPS[1:]:
        digit = digits[g]
        base = digit.base
        dg = per_group[g]
        dg[:, :, 0] = 0.06 * p
        dg[:, :, 1] = 0.07 * base[2] * ez
        dg[:, :, 5] = 0.07 * min(base[0], 0.0) * ex
        axis_point = _axis_projection(p, digit)
        dg[:, :, 6] = 0.08 * (p - axis_point)
        if g == "thumb":
            dg[:, :, 4] = 0.08 * (axis_point - base)
            continue
        d = digit.directions[0]
        along = np.maximum((p - base) @ d, 0.0)[:, None] * d
        dg[:, :, 2] = 0.07 * along
        dg[:, :, 7] = _SPREAD_RAD[g] * np.cross(ey, p - base)
        dg[:, :, 8] = {"index": 0.05, "ring": -0.05}.get(g, 0.0) * along
        dg[:, :, 9] = (0.10 if g == "pinky" else 0.0) * along

    for gi, g in enumerate(GROUPS):
        out += groups[:, gi, None, None] * per_group[g]
    return out
