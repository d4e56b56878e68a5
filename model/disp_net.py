"""The Joint Displacement Network: joint-local sensor features + joint embeddings ->
spatio-temporal attention -> per-joint displacements of the initialized joints.

Frames. For initialized joints j (wrist canonical frame, joint 0 = 0) analytic IK
(:func:`pipeline.hand.ik.analytic_ik`, root rotation = identity) against the flat,
zero-shape template gives each joint's accumulated rotation G_k (the product of the local
rotations from the wrist down to and including joint k; a fingertip takes its parent's).
The sphere sensor's points arrive already in joint k's frame T_k = [G_k | j_k].

Joint embedding. The paper embeds T_k^-1 j_k; read literally, with T_k the joint's own
frame, that is always 0. We embed the joint expressed in its PARENT's frame,
G_pa(k)^T (j_k - j_pa(k)), and 0 for the wrist. Note what this carries: for a joint whose
parent is the wrist (finger bases, thumb1) it is the joint's position in the wrist frame;
deeper down, IK aligns the parent's rest bone exactly with the bone to k, so it is the
rest bone direction scaled by the initialized bone length.

Displacement. The last Linear gives d̄_k in the template frame; it is rotated back to the
wrist frame by the parent's accumulated rotation, d_k = G_pa(k) d̄_k (the paper's product of
the rotations of k's ancestors, k's own excluded). The wrist's displacement is 0. Output
joints = j + d.

Units. Lengths enter and leave the network in units of ``length_scale`` (default 25 mm,
the sensor radius): sensor points and joint embeddings are divided by it and the output
multiplied by it. In metres the point coordinates (~0.02) are ~50x smaller than the unit
normals beside them, and the first layer all but ignores where the surface is; on the
default data this scaling takes the val MPJPE gain of the network from 0.1 mm to 1.2 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import torch
from torch import nn

from model.pointnet import JointPointNet
from pipeline.hand.ik import analytic_ik
from pipeline.hand.kinematic_tree import NUM_JOINTS, PARENTS_21


def sinusoidal_encoding(positions: torch.Tensor, dim: int) -> torch.Tensor:
    """Transformer sinusoidal encoding. positions (L,) -> (L, dim), dim even:
    [sin(p w_0), cos(p w_0), sin(p w_1), ...] with w_i = 10000^(-2i/dim)."""
    if dim % 2:
        raise ValueError(f"sinusoidal encoding needs an even width, got {dim}")
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    angles = positions.to(torch.float32)[:, None] * freq[None]
    return torch.stack([angles.sin(), angles.cos()], -1).reshape(len(positions), dim)


def positional_encoding_2d(frames: int, joints: int, dim: int) -> torch.Tensor:
    """2-D sinusoidal encoding over (time, joint) -> (frames, joints, dim): the first half of
    the channels encodes the frame index, the second half the joint index. dim % 4 == 0."""
    if dim % 4:
        raise ValueError(f"2-D positional encoding needs a width divisible by 4, got {dim}")
    half = dim // 2
    time = sinusoidal_encoding(torch.arange(frames), half)[:, None].expand(frames, joints, half)
    joint = sinusoidal_encoding(torch.arange(joints), half)[None].expand(frames, joints, half)
    return torch.cat([time, joint], -1)


def template_joints(hand) -> torch.Tensor:
    """The flat, zero-shape hand's 21 rest joints relative to the wrist, (21,3) metres, of a
    :class:`pipeline.hand.layer.HandModel` (pose 0 = the flat hand)."""
    zeros = hand.v_template.new_zeros
    with torch.no_grad():
        joints = hand(zeros(1, 3), zeros(1, hand.pose_dim)).joints[0]
    return joints - joints[0]


def parent_frame_offsets(joints: torch.Tensor, global_rotations: torch.Tensor) -> torch.Tensor:
    """Each joint in its parent's frame: G_pa(k)^T (j_k - j_pa(k)); 0 for the wrist.

    joints (...,21,3), global_rotations (...,21,3,3) -> (...,21,3)."""
    parents = list(PARENTS_21[1:])
    rel = joints[..., 1:, :] - joints[..., parents, :]
    local = (global_rotations[..., parents, :, :].transpose(-1, -2) @ rel[..., None])[..., 0]
    return torch.cat([torch.zeros_like(local[..., :1, :]), local], -2)


def rotate_to_wrist_frame(local_displacement: torch.Tensor, global_rotations: torch.Tensor) -> torch.Tensor:
    """d_k = G_pa(k) d̄_k for k >= 1, d_0 = 0. local_displacement (...,21,3),
    global_rotations (...,21,3,3) -> (...,21,3) in the wrist frame (metres)."""
    parents = list(PARENTS_21[1:])
    rotated = (global_rotations[..., parents, :, :] @ local_displacement[..., 1:, :, None])[..., 0]
    return torch.cat([torch.zeros_like(rotated[..., :1, :]), rotated], -2)


class TokenMLPLayer(nn.Module):
    """The attention ablation: a post-LN encoder layer whose self-attention is replaced by
    a per-token Linear(d, d) (no exchange between tokens), followed by the same FFN."""

    def __init__(self, dim: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.mix = nn.Linear(dim, dim)
        self.ffn = nn.Sequential(nn.Linear(dim, ffn), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ffn, dim))
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.drop1, self.drop2 = nn.Dropout(dropout), nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.norm1(x + self.drop1(self.mix(x)))
        return self.norm2(x + self.drop2(self.ffn(x)))


class SpatioTemporalBlock(nn.Module):
    """Temporal self-attention (each joint attends to itself in every frame), then spatial
    self-attention (each joint attends to every joint of the same frame); each a post-LN
    encoder layer with FFN. With ``use_attention=False`` both are :class:`TokenMLPLayer`."""

    def __init__(self, dim: int, heads: int, ffn: int, dropout: float, use_attention: bool) -> None:
        super().__init__()

        def layer() -> nn.Module:
            if use_attention:
                return nn.TransformerEncoderLayer(dim, heads, ffn, dropout, batch_first=True)
            return TokenMLPLayer(dim, ffn, dropout)

        self.temporal, self.spatial = layer(), layer()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (B,T,J,d) -> (B,T,J,d)."""
        b, t, j, d = x.shape
        x = self.temporal(x.transpose(1, 2).reshape(b * j, t, d)).reshape(b, j, t, d).transpose(1, 2)
        return self.spatial(x.reshape(b * t, j, d)).reshape(b, t, j, d)


@dataclass
class DisplacementOutput:
    """joints (B,T,21,3) = init joints + displacement; displacement (B,T,21,3) in the wrist
    frame (wrist row 0); global_rotations (B,T,21,3,3) the IK rotations G_k used. Metres."""

    joints: torch.Tensor
    displacement: torch.Tensor
    global_rotations: torch.Tensor


class JointDisplacementNet(nn.Module):
    """See the module docstring for the frames.

    Args:
        template_joints: (21,3) rest joints of the flat, zero-shape hand relative to the
            wrist (metres); kept as a buffer.
        point_widths: the joint PointNet's widths (published 64, 128, 128).
        embed_widths: the joint embedding MLP's widths (published 64, 128).
        heads, blocks, ffn, dropout: transformer sizes (published 4, 2, 512, 0.1); the token
            width is point_widths[-1] + embed_widths[-1] (published 256).
        use_attention: False replaces every attention layer by :class:`TokenMLPLayer`.
        use_sensor: False makes the point-set feature 0 (as a sensor radius of 0 does);
            the joint embedding is kept.
        max_frames: longest window the positional encoding covers.
        length_scale: metres per network length unit (see the module docstring).
    """

    def __init__(self, template_joints, point_widths: Sequence[int] = (64, 128, 128),
                 embed_widths: Sequence[int] = (64, 128), heads: int = 4, blocks: int = 2,
                 ffn: int = 512, dropout: float = 0.1, use_attention: bool = True,
                 use_sensor: bool = True, max_frames: int = 64, length_scale: float = 0.025) -> None:
        super().__init__()
        template = torch.as_tensor(template_joints, dtype=torch.float32)
        if template.shape != (NUM_JOINTS, 3):
            raise ValueError(f"template_joints must have shape (21, 3), got {tuple(template.shape)}")
        if not length_scale > 0:
            raise ValueError(f"length_scale must be positive, got {length_scale}")
        self.register_buffer("template_joints", template)
        self.config = {"template_joints": template.tolist(), "point_widths": list(point_widths),
                       "embed_widths": list(embed_widths), "heads": heads, "blocks": blocks, "ffn": ffn,
                       "dropout": dropout, "use_attention": use_attention, "use_sensor": use_sensor,
                       "max_frames": max_frames, "length_scale": length_scale}
        self.use_sensor, self.length_scale = use_sensor, length_scale
        self.point_net = JointPointNet(point_widths)
        layers: list[nn.Module] = []
        for c_in, c_out in zip((3, *embed_widths[:-1]), embed_widths):
            layers += [nn.Linear(c_in, c_out), nn.ReLU()]
        self.embed = nn.Sequential(*layers[:-1])
        dim = point_widths[-1] + embed_widths[-1]
        self.register_buffer("positional", positional_encoding_2d(max_frames, NUM_JOINTS, dim), persistent=False)
        self.blocks = nn.ModuleList(SpatioTemporalBlock(dim, heads, ffn, dropout, use_attention)
                                    for _ in range(blocks))
        self.out = nn.Linear(dim, 3)

    def forward(self, init_joints: torch.Tensor, sphere: torch.Tensor, sphere_mask: torch.Tensor) -> DisplacementOutput:
        """init_joints (B,T,21,3) wrist frame, metres; sphere (B,T,21,K,6) points + normals
        in each joint's frame T_k; sphere_mask (B,T,21,K) bool. IK runs on the detached
        init joints (the frames are sensor geometry, not a gradient path)."""
        b, t = init_joints.shape[:2]
        if t > self.positional.shape[0]:
            raise ValueError(f"window of {t} frames exceeds max_frames={self.positional.shape[0]}")
        base = init_joints.detach()
        rot = analytic_ik(base.reshape(b * t, NUM_JOINTS, 3), self.template_joints.to(base.dtype)
                          ).global_rotations.reshape(b, t, NUM_JOINTS, 3, 3)
        scale = self.length_scale
        if self.use_sensor:
            feature = self.point_net(torch.cat([sphere[..., :3] / scale, sphere[..., 3:]], -1), sphere_mask)
        else:
            feature = init_joints.new_zeros(b, t, NUM_JOINTS, self.point_net.out_dim)
        x = torch.cat([feature, self.embed(parent_frame_offsets(base, rot) / scale)], -1) + self.positional[:t]
        for block in self.blocks:
            x = block(x)
        disp = rotate_to_wrist_frame(self.out(x) * scale, rot)
        return DisplacementOutput(init_joints + disp, disp, rot)
