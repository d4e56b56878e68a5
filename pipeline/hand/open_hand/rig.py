"""Rigging the open hand: skinning weights, the joint regressor, fingertip vertices.

Vertices (V,3) in metres; weights (V,16) over MANO's joints; regressor (16,V).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from pipeline.hand.open_hand.design import Digit, PalmDesign
from pipeline.hand.open_hand.surface import digit_segment_sdfs, palm_sdf


def part_labels(v: np.ndarray, palm: PalmDesign, digits: dict[str, Digit]) -> np.ndarray:
    """(V,) the MANO joint (0..15) whose bone is nearest each vertex.

    A vertex nearest the palm belongs to the wrist (0); one nearest a digit's i-th bone
    capsule belongs to that digit's i-th joint (the joint whose rotation moves that bone).
    """
    fields = [palm_sdf(v, palm)]
    owners = [0]
    for digit in digits.values():
        fields.extend(digit_segment_sdfs(v, digit))
        owners.extend(digit.joints[:3])
    return np.asarray(owners)[np.argmin(np.stack(fields), axis=0)]


def vertex_neighbours(f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Directed edge list (E,2) of the mesh, each undirected edge once per direction, and degrees (V,)."""
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.concatenate([e, e[:, ::-1]]), axis=0)
    return e, np.bincount(e[:, 0], minlength=n).astype(np.float64)


def skinning_weights(labels: np.ndarray, f: np.ndarray, iterations: int, rate: float = 0.5) -> np.ndarray:
    """Smooth weights (V,16) from hard labels by diffusion over the mesh graph.

    Each iteration mixes a vertex's weights with its neighbours' mean; rows keep summing to
    one and stay non-negative. With ~5 mm edges, 4 iterations blend over about +-8 mm
    around each joint.
    """
    n = len(labels)
    w = np.zeros((n, 16))
    w[np.arange(n), labels] = 1.0
    edges, degree = vertex_neighbours(f, n)
    for _ in range(iterations):
        mean = np.zeros_like(w)
        np.add.at(mean, edges[:, 0], w[edges[:, 1]])
        w = (1 - rate) * w + rate * mean / degree[:, None]
    return w / w.sum(axis=1, keepdims=True)


def _ring(v: np.ndarray, centre: np.ndarray, axis: np.ndarray, band: float, radius: float) -> np.ndarray:
    """Indices of vertices in the slab |(v-c).axis| < band within ``radius`` of the axis."""
    rel = v - centre
    along = rel @ axis
    radial = np.linalg.norm(rel - along[:, None] * axis, axis=1)
    return np.nonzero((np.abs(along) < band) & (radial < radius))[0]


def regressor_weights(points: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Non-negative weights (K,) summing to one with ``weights @ points == target``.

    Closest to uniform in the least-squares sense (NNLS with the affine constraints
    weighted heavily), then polished to satisfy them exactly on its support.
    """
    k = len(points)
    scale = 1e3  # metres -> millimetres for conditioning
    a_eq = np.vstack([points.T * scale, np.ones((1, k))])
    b_eq = np.concatenate([target * scale, [1.0]])
    lam = 1e4
    a = np.vstack([lam * a_eq, np.eye(k)])
    b = np.concatenate([lam * b_eq, np.full(k, 1.0 / k)])
    w, _ = nnls(a, b, maxiter=50 * k)
    support = w > 1e-9
    sub = a_eq[:, support]
    w[support] += sub.T @ np.linalg.solve(sub @ sub.T, b_eq - a_eq @ w)
    if (w < -1e-9).any() or np.abs(a_eq @ w - b_eq).max() > 1e-6:
        raise RuntimeError("joint lies outside the convex hull of its vertex ring")
    return np.clip(w, 0.0, None)


def joint_regressor(v: np.ndarray, joints16: np.ndarray, digits: dict[str, Digit],
                    band: float) -> np.ndarray:
    """(16,V) regressor that reproduces ``joints16`` from the rest vertices exactly.

    Each joint is an affine, non-negative combination of the ring of vertices around it
    (the cross-section perpendicular to its bone), so shape changes move the joint the way
    they move the surface around it.
    """
    reg = np.zeros((16, len(v)))
    rings = {0: _ring(v, joints16[0], np.array([1.0, 0.0, 0.0]), band, 0.05)}
    for digit in digits.values():
        for i, joint in enumerate(digit.joints[:3]):
            axis = digit.directions[i] if i == 0 else digit.directions[i - 1] + digit.directions[i]
            axis = axis / np.linalg.norm(axis)
            # the thumb's CMC sits deep in the thenar: its ring must reach the dorsal side
            reach = 2.6 if (digit.name == "thumb" and i == 0) else 1.7
            rings[joint] = _ring(v, joints16[joint], axis, band, reach * digit.radii[i])
    for joint, idx in rings.items():
        if len(idx) < 4:
            raise RuntimeError(f"joint {joint}: only {len(idx)} vertices around it")
        reg[joint, idx] = regressor_weights(v[idx], joints16[joint])
    return reg


def tip_vertices(v: np.ndarray, labels: np.ndarray, digits: dict[str, Digit]) -> np.ndarray:
    """(5,) vertex ids of the fingertips in thumb, index, middle, ring, pinky order: the
    vertex of each distal segment farthest along the digit's last bone."""
    out = []
    for name in ("thumb", "index", "middle", "ring", "pinky"):
        digit = digits[name]
        idx = np.nonzero(labels == digit.joints[2])[0]
        reach = (v[idx] - digit.joint_positions()[2]) @ digit.directions[2]
        out.append(idx[np.argmax(reach)])
    return np.asarray(out, dtype=np.int64)
