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


def articulate(axes: HandAxes, curl: np.ndarray, spread: np.ndarray, opposition: float,
               thumb_flex: np.ndarray) -> np.ndarray:
    """Pose (45,) from anatomical parameters (radians for angles).

    curl (4,) per finger (index, middle, ring, pinky) in [0, 1]: MCP 85 deg, PIP 100 deg,
    DIP 70 deg at 1; spread (4,) MCP abduction angles; opposition: thumb CMC swing;
    thumb_flex (3,) flexion angles of thumb CMC, MCP and IP.
    """
    rot = np.tile(np.eye(3), (16, 1, 1))
    full_curl = np.deg2rad([85.0, 100.0, 70.0])
    for i, name in enumerate(FINGERS):
        chain = FINGER_CHAINS[name][:3]
        for k, joint in enumerate(chain):
            r = axis_angle_to_matrix(axes.flexion[joint] * curl[i] * full_curl[k])
            if k == 0:
                r = r @ axis_angle_to_matrix(axes.spread * spread[i])
            rot[joint] = r
    thumb = FINGER_CHAINS["thumb"][:3]
    rot[thumb[0]] = axis_angle_to_matrix(axes.opposition * opposition) @ axis_angle_to_matrix(
        axes.flexion[thumb[0]] * thumb_flex[0])
    rot[thumb[1]] = axis_angle_to_matrix(axes.flexion[thumb[1]] * thumb_flex[1])
    rot[thumb[2]] = axis_angle_to_matrix(axes.flexion[thumb[2]] * thumb_flex[2])
    return matrix_to_axis_angle(rot[1:]).reshape(45)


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
    poses = np.empty((n, 45))
    kinds = rng.choice(len(_GRASP_TYPES), size=n, p=_GRASP_PROBS)
    for s in range(n):
        kind = _GRASP_TYPES[kinds[s]]
        if kind == "power":
            curl = np.clip(rng.uniform(0.5, 0.95) + rng.normal(0, 0.08, 4), 0, 1)
            opp, tflex = rng.uniform(d(35), d(70)), [rng.uniform(0, d(20)), rng.uniform(d(10), d(40)), rng.uniform(d(5), d(45))]
        elif kind == "precision":
            curl = np.clip(np.r_[rng.uniform(0.3, 0.6), rng.uniform(0.0, 0.8, 3)], 0, 1)
            opp, tflex = rng.uniform(d(40), d(65)), [rng.uniform(0, d(15)), rng.uniform(d(5), d(30)), rng.uniform(d(5), d(35))]
        elif kind == "tripod":
            curl = np.clip(np.r_[rng.uniform(0.35, 0.6, 2), rng.uniform(0.5, 1.0, 2)], 0, 1)
            opp, tflex = rng.uniform(d(40), d(65)), [rng.uniform(0, d(15)), rng.uniform(d(10), d(30)), rng.uniform(d(10), d(35))]
        elif kind == "lateral":
            curl = np.clip(rng.uniform(0.7, 1.0) + rng.normal(0, 0.05, 4), 0, 1)
            opp, tflex = rng.uniform(d(-5), d(20)), [rng.uniform(0, d(10)), rng.uniform(0, d(20)), rng.uniform(0, d(20))]
        else:
            curl = rng.uniform(0.0, 0.3, 4)
            opp, tflex = rng.uniform(d(-10), d(30)), [0.0, rng.uniform(0, d(15)), rng.uniform(0, d(15))]
        spread = rng.normal(0, d(5), 4) * (2.0 if kind == "open" else 1.0)
        pose = articulate(axes, curl, spread, opp, np.asarray(tflex))
        noise = rng.normal(0, d(3), (15, 3))
        rot = axis_angle_to_matrix(pose.reshape(15, 3)) @ axis_angle_to_matrix(noise)
        poses[s] = matrix_to_axis_angle(rot).reshape(45)
    return poses


def pose_pca(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PCA of poses (N,45): (mean (45,), components (45,45) orthonormal rows by decreasing
    variance, coefficients (N,45) so that poses = mean + coeffs @ components)."""
    mean = poses.mean(0)
    centred = poses - mean
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    # deterministic sign: largest-magnitude entry of each component positive
    signs = np.sign(vt[np.arange(len(vt)), np.abs(vt).argmax(1)])
    vt = vt * signs[:, None]
    return mean, vt, centred @ vt.T
