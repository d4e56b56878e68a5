"""The MANO layer: a torch module holding a hand model's buffers and posing it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from pipeline.hand.kinematic_tree import PARENTS_16, TIP_PARENTS
from pipeline.hand.lbs import lbs
from pipeline.hand.mirror import mirror_hand_model
from pipeline.hand.model_file import HandModelData, read_hand_model


@dataclass
class HandOutput:
    """vertices (B,V,3), joints (B,21,3): 16 MANO joints then tips thumb, index, middle,
    ring, pinky; transforms (B,21,4,4): each joint's world frame (rotation accumulated along
    its chain, global orientation included; a tip takes its parent's rotation; translation =
    the joint's position); full_pose (B,48) axis-angle actually applied. Metres."""

    vertices: torch.Tensor
    joints: torch.Tensor
    transforms: torch.Tensor
    full_pose: torch.Tensor


class HandModel(nn.Module):
    """MANO-format hand model as a module.

    Args:
        data: the right-hand model arrays (see :func:`read_hand_model`).
        side: "right", or "left" to mirror the right model.
        num_pca_comps: None for the full 45-D axis-angle pose, else the number of PCA
            components ``hand_pose`` holds (pose = coeffs @ hands_components[:n]).
        flat_hand_mean: True: pose 0 is the flat hand; False: ``hands_mean`` is added.
        dtype: torch.float32 or torch.float64.
    """

    def __init__(self, data: HandModelData, side: str = "right", num_pca_comps: int | None = None,
                 flat_hand_mean: bool = True, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        if side == "left":
            data = mirror_hand_model(data)
        n_comps = data.hands_components.shape[0]
        if num_pca_comps is not None and not 1 <= num_pca_comps <= n_comps:
            raise ValueError(f"num_pca_comps must be in 1..{n_comps}, got {num_pca_comps}")
        self.side = side
        self.num_pca_comps = num_pca_comps
        self.flat_hand_mean = flat_hand_mean

        def buf(name: str, value: np.ndarray, as_dtype=dtype) -> None:
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(value), dtype=as_dtype))

        buf("v_template", data.v_template)
        buf("shapedirs", data.shapedirs)
        buf("posedirs", data.posedirs)
        buf("j_regressor", data.j_regressor)
        buf("weights", data.weights)
        buf("hands_components", data.hands_components[: num_pca_comps or n_comps])
        buf("hands_mean", data.hands_mean)
        buf("faces", data.faces, torch.long)
        buf("tip_vertex_ids", data.tip_vertex_ids, torch.long)

    @property
    def num_betas(self) -> int:
        return self.shapedirs.shape[-1]

    @property
    def pose_dim(self) -> int:
        return self.num_pca_comps or 45

    def forward(self, global_orient: torch.Tensor, hand_pose: torch.Tensor,
                betas: torch.Tensor | None = None, transl: torch.Tensor | None = None) -> HandOutput:
        """global_orient (B,3) axis-angle; hand_pose (B,45) axis-angle, or (B,n) PCA
        coefficients; betas (B,S') with S' <= the model's components (default zeros);
        transl (B,3) metres (default zeros)."""
        batch = global_orient.shape[0]
        if hand_pose.shape != (batch, self.pose_dim):
            raise ValueError(f"hand_pose must have shape ({batch}, {self.pose_dim}), got {tuple(hand_pose.shape)}")
        zeros = global_orient.new_zeros
        betas = zeros((batch, self.num_betas)) if betas is None else betas
        if betas.shape[-1] > self.num_betas:
            raise ValueError(f"betas has {betas.shape[-1]} components; the model has {self.num_betas}")
        pose = hand_pose @ self.hands_components if self.num_pca_comps else hand_pose
        if not self.flat_hand_mean:
            pose = pose + self.hands_mean
        full_pose = torch.cat([global_orient, pose], -1)
        vertices, joints, frames = lbs(betas, full_pose, self.v_template,
                                       self.shapedirs[..., : betas.shape[-1]], self.posedirs,
                                       self.j_regressor, PARENTS_16, self.weights)
        tips = vertices[:, self.tip_vertex_ids]
        tip_frames = frames[:, list(TIP_PARENTS)].clone()
        tip_frames[..., :3, 3] = tips
        joints = torch.cat([joints, tips], 1)
        transforms = torch.cat([frames, tip_frames], 1)
        if transl is not None:
            vertices = vertices + transl[:, None]
            joints = joints + transl[:, None]
            transforms = transforms.clone()
            transforms[..., :3, 3] = transforms[..., :3, 3] + transl[:, None]
        return HandOutput(vertices, joints, transforms, full_pose)


def load_hand_model(path: str | Path, side: str = "right", *, num_pca_comps: int | None = None,
                    flat_hand_mean: bool = True, dtype: torch.dtype = torch.float32) -> HandModel:
    """Read a MANO-format file (official ``.pkl``, plain-numpy ``.pkl`` or ``.npz``) and
    return the posing module; see :class:`HandModel` for the options."""
    return HandModel(read_hand_model(path), side=side, num_pca_comps=num_pca_comps,
                     flat_hand_mean=flat_hand_mean, dtype=dtype)


def model_with_template(data: HandModelData, template: np.ndarray, side: str = "right",
                        dtype: torch.dtype = torch.float64) -> HandModel:
    """The model with a subject's shaped template (V,3) in place of its own, as GRAB's
    ``vtemp`` (and smplx's ``v_template=``) use it; a left template is given in the left
    hand's coordinates (it is mirrored back onto the right model)."""
    import dataclasses

    right_template = template if side == "right" else template * np.array([-1.0, 1.0, 1.0])
    return HandModel(dataclasses.replace(data, v_template=np.asarray(right_template, dtype=np.float64)),
                     side=side, dtype=dtype)
