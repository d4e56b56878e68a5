"""Analytic IK: exact on joints made by FK from twist-free poses."""

from __future__ import annotations

import torch

from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.ik import analytic_ik, chain_positions
from pipeline.hand.kinematic_tree import CHILD_21, PARENTS_21
from pipeline.hand.lbs import forward_kinematics
from pipeline.hand.layer import HandModel


def _rest_joints21(open_hand):
    model = HandModel(open_hand, dtype=torch.float64)
    return model(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64)).joints[0]


def _twist_free_local_rotations(template, batch, seed):
    """(B,21,3,3): random global orient; joints 1..15 rotate about axes perpendicular to
    their (rest-frame) child bone; tips carry no rotation."""
    g = torch.Generator().manual_seed(seed)
    aa = torch.zeros(batch, 21, 3, dtype=torch.float64)
    aa[:, 0] = torch.randn(batch, 3, generator=g, dtype=torch.float64)
    for k in range(1, 16):
        bone = template[CHILD_21[k - 1]] - template[k]
        bone = bone / bone.norm()
        r = torch.randn(batch, 3, generator=g, dtype=torch.float64)
        perp = r - (r @ bone)[:, None] * bone
        perp = perp / perp.norm(dim=1, keepdim=True)
        aa[:, k] = perp * torch.empty(batch, 1, dtype=torch.float64).uniform_(-1.5, 1.5, generator=g)
    return axis_angle_to_matrix(aa)


def test_ik_reproduces_fk_joints(open_hand):
    template = _rest_joints21(open_hand)
    local = _twist_free_local_rotations(template, batch=64, seed=0)
    frames = forward_kinematics(local, template.expand(64, -1, -1), PARENTS_21)
    joints = frames[..., :3, 3]
    result = analytic_ik(joints, template, root_rotation=local[:, 0])
    rebuilt = chain_positions(result.global_rotations, template, joints[:, 0])
    assert (rebuilt - joints).abs().max() < 1e-6
    # twist-free input: the rotations themselves are recovered, and the frames equal FK's
    assert (result.local_rotations - local[:, :16]).abs().max() < 1e-6
    assert (result.frames - frames).abs().max() < 1e-6


def test_ik_of_the_rest_pose_is_identity(open_hand):
    template = _rest_joints21(open_hand)
    result = analytic_ik(template[None], template)
    eye = torch.eye(3, dtype=torch.float64).expand(1, 21, 3, 3)
    torch.testing.assert_close(result.global_rotations, eye, atol=1e-12, rtol=0)


def test_ik_aligns_bones_of_a_posed_mano_hand(open_hand):
    """For a real (twisting) pose, each template bone still maps onto the target bone direction."""
    model = HandModel(open_hand, dtype=torch.float64)
    g = torch.Generator().manual_seed(1)
    out = model(torch.zeros(4, 3, dtype=torch.float64), 0.4 * torch.randn(4, 45, generator=g, dtype=torch.float64))
    template = _rest_joints21(open_hand)
    result = analytic_ik(out.joints, template)
    for k in range(1, 16):
        c = CHILD_21[k - 1]
        target = out.joints[:, c] - out.joints[:, k]
        mapped = (result.global_rotations[:, k] @ (template[c] - template[k])[..., None])[..., 0]
        cos = (target * mapped).sum(-1) / (target.norm(dim=-1) * mapped.norm(dim=-1))
        assert (cos > 1 - 1e-10).all()
