"""Assemble the open, MANO-format right hand (no licensed data involved).

``build_open_hand(OpenHandParams())`` gives a :class:`HandModelData` that
:func:`pipeline.hand.model_file.write_hand_model` writes as a pickle ``smplx.MANO`` loads.
Deterministic: the same params give the same arrays (and bytes).

posedirs are zero: the open hand has no pose-corrective blend shapes (the layer still
applies a file's posedirs exactly as MANO does, so a real MANO file gets its correctives).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.hand.kinematic_tree import PARENTS_16
from pipeline.hand.model_file import HandModelData
from pipeline.hand.open_hand.design import default_digits, default_palm, rest_joints
from pipeline.hand.open_hand.rig import joint_regressor, part_labels, skinning_weights, tip_vertices
from pipeline.hand.open_hand.shape_space import group_weights, shape_displacements
from pipeline.hand.open_hand.surface import mesh_hand_surface
from pipeline.hand.pose_space import hand_axes, pose_pca, sample_grasp_poses


@dataclass(frozen=True)
class OpenHandParams:
    """pitch: marching-cubes grid (m), sets the vertex count (5 mm: ~2300 vertices);
    relax_iterations: mesh evening passes; skin_iterations: weight diffusion passes;
    regressor_band: half-width (m) of the vertex ring regressed into each joint;
    pose_samples: grasp poses behind hands_components; seed: for those samples."""

    pitch: float = 0.005
    relax_iterations: int = 20
    skin_iterations: int = 4
    regressor_band: float = 0.004
    pose_samples: int = 4000
    seed: int = 0


def build_open_hand(params: OpenHandParams = OpenHandParams()) -> HandModelData:
    """Build the open hand model from its anatomical design."""
    palm, digits = default_palm(), default_digits()
    vertices, faces = mesh_hand_surface(palm, digits, params.pitch, params.relax_iterations)
    labels = part_labels(vertices, palm, digits)
    weights = skinning_weights(labels, faces, params.skin_iterations)
    joints21 = rest_joints(digits)
    joints16 = joints21[:16]
    regressor = joint_regressor(vertices, joints16, digits, params.regressor_band)
    tips = tip_vertices(vertices, labels, digits)
    shapedirs = shape_displacements(vertices, group_weights(weights, digits), digits)
    rest21 = np.concatenate([joints16, vertices[tips]])
    poses = sample_grasp_poses(hand_axes(rest21), params.pose_samples, np.random.default_rng(params.seed))
    # vectorized sin/cos may differ in the last bit between runs (SIMD head/tail paths);
    # rounding the samples to float32 makes the PCA, and so the file's bytes, reproducible
    poses = poses.astype(np.float32).astype(np.float64)
    mean, components, variance = pose_pca(poses)
    return HandModelData(
        v_template=vertices, faces=faces, shapedirs=shapedirs,
        posedirs=np.zeros((len(vertices), 3, 135)), j_regressor=regressor, weights=weights,
        parents=np.asarray(PARENTS_16, dtype=np.int64), joints=joints16,
        hands_components=components, hands_mean=mean, tip_vertex_ids=tips,
        extra={"hands_variance": variance, "model_name": "gears-open-hand-right-v1"},
    )
