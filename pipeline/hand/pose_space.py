"""Hand articulation in anatomical terms: flexion/spread axes, named poses, a grasp-pose prior.

Works for any right-hand MANO-format model: the axes come from its rest joints (21,3).
A pose is the 45-D axis-angle of joints 1..15 (``flat_hand_mean=True`` convention), each
joint's rotation expressed in its parent's frame; at rest every frame is the world frame,
so a rest-frame axis is also the local axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.hand.kinematic_tree import FINGER_CHAINS

FINGERS = ("index", "middle", "ring", "pinky")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class HandAxes:
    """Rest-frame rotation axes (unit, (3,)) of a right hand.

    flexion[j] for joints 1..15 (index j): positive angle curls the digit toward the palm;
    spread: positive angle turns a finger toward the thumb side; opposition: positive angle
    swings the thumb in front of the palm.
    """

    flexion: dict[int, np.ndarray]
    spread: np.ndarray
    opposition: np.ndarray


def hand_axes(rest_joints: np.ndarray) -> HandAxes:
    """Axes from the rest joints (21,3) of a right hand (16 MANO joints then 5 tips)."""
    j = rest_joints
    wrist, middle_mcp = j[0], j[4]
    along = _unit(middle_mcp - wrist)
    across = _unit(j[1] - j[7])                           # pinky knuckle -> index knuckle
    palm_normal = _unit(np.cross(across, along))          # direction the palm faces
    palm_centre = (wrist + middle_mcp) / 2 + 0.012 * palm_normal
    flexion = {}
    for name, chain in FINGER_CHAINS.items():
        for joint, child in zip(chain[:3], chain[1:]):
            bone = _unit(j[child] - j[joint])
            if name == "thumb":
                toward = palm_centre - j[joint]
                toward -= (toward @ bone) * bone
                flexion[joint] = _unit(np.cross(bone, _unit(toward)))
            else:
                flexion[joint] = _unit(np.cross(bone, palm_normal))
    return HandAxes(flexion, spread=-palm_normal, opposition=-along)


FULL_CURL_DEG = (85.0, 100.0, 70.0)  # MCP, PIP, DIP flexion of a finger at curl 1


def articulate_joints(axes: HandAxes, flexion, spread, opposition) -> np.ndarray:
    """Poses (...,45) from per-joint flexion angles, batched (radians).

    flexion (...,15) for joints 1..15 (MANO order; the thumb's CMC, MCP, IP are 13..15);
    spread (...,4) MCP abduction of index, middle, ring, pinky; opposition (...) the
    thumb CMC's swing in front of the palm (applied before its flexion).
    """
    flexion, spread = np.asarray(flexion, dtype=np.float64), np.asarray(spread, dtype=np.float64)
    opposition = np.asarray(opposition, dtype=np.float64)
    lead = flexion.shape[:-1]
    flex_axes = np.stack([axes.flexion[j] for j in range(1, 16)])                # (15,3)
    rot = np.broadcast_to(np.eye(3), lead + (16, 3, 3)).copy()
    rot[..., 1:, :, :] = axis_angle_to_matrix(flexion[..., None] * flex_axes)     # all joints at once
    mcps = [FINGER_CHAINS[name][0] for name in FINGERS]
    rot[..., mcps, :, :] = rot[..., mcps, :, :] @ axis_angle_to_matrix(spread[..., None] * axes.spread)
    cmc = FINGER_CHAINS["thumb"][0]
    rot[..., cmc, :, :] = axis_angle_to_matrix(opposition[..., None] * axes.opposition) @ rot[..., cmc, :, :]
    return matrix_to_axis_angle(rot[..., 1:, :, :]).reshape(lead + (45,))


def curl_flexion(curl, thumb_flex) -> np.ndarray:
    """Per-joint flexion (...,15) from finger curls (...,4) (index, middle, ring, pinky)
    and thumb CMC/MCP/IP flexion angles (...,3)."""
    curl, thumb_flex = np.asarray(curl, dtype=np.float64), np.asarray(thumb_flex, dtype=np.float64)
    flex = np.zeros(curl.shape[:-1] + (15,))
    full = np.deg2rad(FULL_CURL_DEG)
    for i, name in enumerate(FINGERS):
        for k, joint in enumerate(FINGER_CHAINS[name][:3]):
            flex[..., joint - 1] = curl[..., i] * full[k]
    for k, joint in enumerate(FINGER_CHAINS["thumb"][:3]):
        flex[..., joint - 1] = thumb_flex[..., k]
    return flex


def articulate(axes: HandAxes, curl, spread, opposition, thumb_flex) -> np.ndarray:
    """Poses (...,45) from anatomical parameters (radians for angles), batched.

    curl (...,4) per finger (index, middle, ring, pinky) in [0, 1]: MCP 85 deg, PIP 100 deg,
    DIP 70 deg at 1; spread (...,4) MCP abduction angles; opposition (...) thumb CMC swing;
    thumb_flex (...,3) flexion angles of thumb CMC, MCP and IP.
    """
    return articulate_joints(axes, curl_flexion(curl, thumb_flex), spread, opposition)


def named_pose(axes: HandAxes, name: str) -> np.ndarray:
    """(45,) pose for 'flat', 'fist', 'pinch', 'spread', 'power' or 'tripod'."""
    d = np.deg2rad
    table = {
        "flat": ([0, 0, 0, 0], [0, 0, 0, 0], 0.0, [0, 0, 0]),
        "fist": ([1.0, 1.0, 1.0, 1.0], [0, 0, 0, 0], d(40), [d(10), d(35), d(40)]),
        "pinch": ([0.42, 0.30, 0.25, 0.20], [0, 0, 0, 0], d(55), [d(10), d(20), d(25)]),
        "spread": ([0, 0, 0, 0], [d(12), d(2), d(-10), d(-22)], d(-10), [0, 0, 0]),
        "power": ([0.65, 0.7, 0.72, 0.75], [0, 0, 0, 0], d(60), [d(15), d(25), d(20)]),
        "tripod": ([0.45, 0.45, 0.7, 0.8], [0, 0, 0, 0], d(55), [d(10), d(20), d(25)]),
    }
    if name not in table:
        raise ValueError(f"unknown pose {name!r}; choose from {', '.join(table)}")
    curl, spread, opp, tflex = table[name]
    return articulate(axes, np.asarray(curl), np.asarray(spread), opp, np.asarray(tflex))


_GRASP_TYPES = ("power", "precision", "tripod", "lateral", "open")
_GRASP_PROBS = (0.35, 0.2, 0.15, 0.1, 0.2)


def sample_grasp_poses(axes: HandAxes, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,45) poses from a mixture of grasp types (power wrap, precision pinch, tripod,
    lateral, open hand), with per-finger variation and 3 deg of per-joint noise on every
    axis (so all 45 directions have variance)."""
    d = np.deg2rad
    kinds = rng.choice(len(_GRASP_TYPES), size=n, p=_GRASP_PROBS)
    u = rng.uniform
    # per kind: curl (n,4), opposition (n,), thumb flexion (n,3) -- all drawn, then selected
    curl = {
        "power": u(0.5, 0.95, (n, 1)) + rng.normal(0, 0.08, (n, 4)),
        "precision": np.c_[u(0.3, 0.6, n), u(0.0, 0.8, (n, 3))],
        "tripod": np.c_[u(0.35, 0.6, (n, 2)), u(0.5, 1.0, (n, 2))],
        "lateral": u(0.7, 1.0, (n, 1)) + rng.normal(0, 0.05, (n, 4)),
        "open": u(0.0, 0.3, (n, 4)),
    }
    opposition = {"power": u(d(35), d(70), n), "precision": u(d(40), d(65), n),
                  "tripod": u(d(40), d(65), n), "lateral": u(d(-5), d(20), n), "open": u(d(-10), d(30), n)}
    thumb = {
        "power": np.c_[u(0, d(20), n), u(d(10), d(40), n), u(d(5), d(45), n)],
        "precision": np.c_[u(0, d(15), n), u(d(5), d(30), n), u(d(5), d(35), n)],
        "tripod": np.c_[u(0, d(15), n), u(d(10), d(30), n), u(d(10), d(35), n)],
        "lateral": np.c_[u(0, d(10), n), u(0, d(20), n), u(0, d(20), n)],
        "open": np.c_[np.zeros(n), u(0, d(15), n), u(0, d(15), n)],
    }
    pick = np.stack([kinds == i for i in range(len(_GRASP_TYPES))])
    sel_curl = sum(pick[i][:, None] * curl[k] for i, k in enumerate(_GRASP_TYPES))
    sel_opp = sum(pick[i] * opposition[k] for i, k in enumerate(_GRASP_TYPES))
    sel_thumb = sum(pick[i][:, None] * thumb[k] for i, k in enumerate(_GRASP_TYPES))
    spread = rng.normal(0, d(5), (n, 4)) * np.where(kinds == _GRASP_TYPES.index("open"), 2.0, 1.0)[:, None]
    pose = articulate(axes, np.clip(sel_curl, 0, 1), spread, sel_opp, sel_thumb)
    noise = rng.normal(0, d(3), (n, 15, 3))
    rot = axis_angle_to_matrix(pose.reshape(n, 15, 3)) @ axis_angle_to_matrix(noise)
    return matrix_to_axis_angle(rot).reshape(n, 45)


def pose_pca(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PCA of poses (N,45): mean (45,), components (45,45) orthonormal rows by decreasing
    variance (poses ~ mean + coeffs @ components), and the variance along each (45,)."""
    mean = poses.mean(0)
    _, sing, vt = np.linalg.svd(poses - mean, full_matrices=False)
    # deterministic sign: largest-magnitude entry of each component positive
    signs = np.sign(vt[np.arange(len(vt)), np.abs(vt).argmax(1)])
    return mean, vt * signs[:, None], sing**2 / (len(poses) - 1)
