"""The MANO layer against smplx (an independent implementation) and its own invariants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import smplx
import torch

from pipeline.geometry.rotations import axis_angle_to_matrix, mirror_axis_angle, mirror_points
from pipeline.hand.kinematic_tree import PARENTS_16, TIP_PARENTS
from pipeline.hand.layer import HandModel, load_hand_model
from pipeline.hand.model_file import write_hand_model


def _random_inputs(batch, n_pose, dtype, seed):
    g = torch.Generator().manual_seed(seed)
    return dict(global_orient=torch.randn(batch, 3, generator=g, dtype=dtype),
                hand_pose=0.6 * torch.randn(batch, n_pose, generator=g, dtype=dtype),
                betas=torch.randn(batch, 10, generator=g, dtype=dtype),
                transl=0.3 * torch.randn(batch, 3, generator=g, dtype=dtype))


# smplx adds 1e-8 to rotation vectors before taking their norm, so agreement in float64
# is to ~1e-8 m, not machine precision.
def _smplx(path, dtype, **kwargs):
    return smplx.MANO(str(path), use_pca=False, flat_hand_mean=True, dtype=dtype, batch_size=1, **kwargs)


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-7), (torch.float32, 1e-6)])
def test_matches_smplx(open_hand_path, dtype, tol):
    ours = load_hand_model(open_hand_path, dtype=dtype)
    ref = _smplx(open_hand_path, dtype)
    x = _random_inputs(16, 45, dtype, seed=1)
    out = ours(**x)
    with torch.no_grad():
        r = ref(**x)
    assert out.vertices.dtype == dtype
    assert (out.vertices - r.vertices).abs().max() < tol
    assert (out.joints[:, :16] - r.joints).abs().max() < tol


def test_posedirs_applied_as_mano(open_hand, tmp_path):
    rng = np.random.default_rng(3)
    with_correctives = dataclasses.replace(open_hand, posedirs=1e-3 * rng.normal(size=open_hand.posedirs.shape))
    path = write_hand_model(with_correctives, tmp_path / "MANO_RIGHT.pkl")
    x = _random_inputs(8, 45, torch.float64, seed=4)
    out = load_hand_model(path, dtype=torch.float64)(**x)
    plain = load_hand_model(tmp_path / "MANO_RIGHT.pkl", dtype=torch.float64)
    with torch.no_grad():
        r = _smplx(path, torch.float64)(**x)
    assert (out.vertices - r.vertices).abs().max() < 1e-7
    # the correctives really changed the surface (so the comparison is not vacuous)
    zero_model = HandModel(open_hand, dtype=torch.float64)
    assert (zero_model(**x).vertices - plain(**x).vertices).abs().max() > 1e-3


def test_pca_and_hand_mean_match_smplx(open_hand_path):
    ours = load_hand_model(open_hand_path, num_pca_comps=12, flat_hand_mean=False, dtype=torch.float64)
    ref = smplx.MANO(str(open_hand_path), use_pca=True, num_pca_comps=12, flat_hand_mean=False,
                     dtype=torch.float64)
    x = _random_inputs(6, 12, torch.float64, seed=5)
    with torch.no_grad():
        r = ref(**x)
    out = ours(**x)
    assert (out.vertices - r.vertices).abs().max() < 1e-7
    assert (out.joints[:, :16] - r.joints).abs().max() < 1e-7


def test_transforms_and_tips(open_hand):
    model = HandModel(open_hand, dtype=torch.float64)
    x = _random_inputs(5, 45, torch.float64, seed=6)
    out = model(**x)
    T = out.transforms
    assert T.shape == (5, 21, 4, 4)
    torch.testing.assert_close(T[..., :3, 3], out.joints)
    rot = T[..., :3, :3]
    eye = torch.eye(3, dtype=torch.float64)
    torch.testing.assert_close(rot @ rot.transpose(-1, -2), eye.expand_as(rot), atol=1e-12, rtol=0)
    torch.testing.assert_close(out.joints[:, 16:], out.vertices[:, open_hand.tip_vertex_ids])
    # frame rotation = product of local rotations along the chain (global orient included)
    local = axis_angle_to_matrix(out.full_pose.reshape(5, 16, 3))
    expected = [local[:, 0]]
    for k in range(1, 16):
        expected.append(expected[PARENTS_16[k]] @ local[:, k])
    expected = torch.stack(expected + [expected[p] for p in TIP_PARENTS], 1)
    torch.testing.assert_close(rot, expected, atol=1e-12, rtol=0)
    # each bone is its joint's frame applied to the rest bone
    rest = model(torch.zeros(5, 3, dtype=torch.float64), torch.zeros(5, 45, dtype=torch.float64),
                 betas=x["betas"])
    for k in range(1, 16):
        p = PARENTS_16[k]
        bone = out.joints[:, k] - out.joints[:, p]
        rest_bone = rest.joints[:, k] - rest.joints[:, p]
        torch.testing.assert_close(bone, (rot[:, p] @ rest_bone[..., None])[..., 0], atol=1e-12, rtol=0)


def test_rest_frames_are_identity(open_hand):
    model = HandModel(open_hand, dtype=torch.float64)
    out = model(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64).expand(1, 21, 3, 3)
    torch.testing.assert_close(out.transforms[..., :3, :3], eye)
    torch.testing.assert_close(out.joints[0, :16], torch.as_tensor(open_hand.joints))


def test_left_hand_is_the_mirror_image(open_hand):
    right = HandModel(open_hand, dtype=torch.float64)
    left = HandModel(open_hand, side="left", dtype=torch.float64)
    x = _random_inputs(4, 45, torch.float64, seed=7)
    mirrored = dict(global_orient=mirror_axis_angle(x["global_orient"]),
                    hand_pose=mirror_axis_angle(x["hand_pose"].reshape(4, 15, 3)).reshape(4, 45),
                    betas=x["betas"], transl=mirror_points(x["transl"]))
    r, l_out = right(**x), left(**mirrored)
    torch.testing.assert_close(l_out.vertices, mirror_points(r.vertices), atol=1e-12, rtol=0)
    torch.testing.assert_close(l_out.joints, mirror_points(r.joints), atol=1e-12, rtol=0)
    # faces flipped: the left mesh still has outward normals (positive volume)
    v, f = l_out.vertices[0], left.faces
    vol = torch.einsum("ij,ij->i", v[f[:, 0]], torch.linalg.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
    assert vol > 0


def test_left_pca_mirrors_right(open_hand):
    right = HandModel(open_hand, num_pca_comps=6, flat_hand_mean=False, dtype=torch.float64)
    left = HandModel(open_hand, side="left", num_pca_comps=6, flat_hand_mean=False, dtype=torch.float64)
    coeffs = torch.randn(3, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(8))
    go = torch.zeros(3, 3, dtype=torch.float64)
    torch.testing.assert_close(left(go, coeffs).vertices, mirror_points(right(go, coeffs).vertices),
                               atol=1e-12, rtol=0)


def test_differentiable(open_hand):
    model = HandModel(open_hand)
    x = {k: v.requires_grad_() for k, v in _random_inputs(2, 45, torch.float32, seed=9).items()}
    x["hand_pose"].data[0] = 0.0  # include the zero-angle case
    model(**x).joints.sum().backward()
    for v in x.values():
        assert v.grad is not None and torch.isfinite(v.grad).all()


def test_bad_shapes_are_rejected(open_hand):
    model = HandModel(open_hand)
    with pytest.raises(ValueError, match="hand_pose must have shape"):
        model(torch.zeros(2, 3), torch.zeros(2, 12))
    with pytest.raises(ValueError, match="side"):
        HandModel(open_hand, side="both")


def test_apply_rigid_moves_the_posed_hand_rigidly(open_hand):
    from scipy.spatial.transform import Rotation

    from pipeline.hand.rigid import apply_rigid

    model = HandModel(open_hand, dtype=torch.float64)
    x = _random_inputs(3, 45, torch.float64, seed=11)
    out = model(**x)
    rot = Rotation.random(3, random_state=0).as_matrix()
    t = np.random.default_rng(0).normal(size=(3, 3))
    root = model(torch.zeros(3, 3, dtype=torch.float64), torch.zeros(3, 45, dtype=torch.float64),
                 betas=x["betas"]).joints[:, 0].numpy()
    orient, transl = apply_rigid(x["global_orient"].numpy(), x["transl"].numpy(), root, rot, t)
    moved = model(torch.as_tensor(orient), x["hand_pose"], betas=x["betas"], transl=torch.as_tensor(transl))
    expected = np.einsum("bij,bvj->bvi", rot, out.vertices.numpy()) + t[:, None]
    np.testing.assert_allclose(moved.vertices.numpy(), expected, atol=1e-12)
