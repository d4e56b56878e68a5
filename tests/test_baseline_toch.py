"""TOCH baseline: the correspondence field against analytic ray-sphere answers, the template
projection, the hand fit recovering a known pose, the network's shapes and loss, and a tiny
end-to-end run (extract -> train -> predict) on a synthetic segment."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch
import trimesh

from model.baselines import toch
from model.baselines.toch.field import (
    closest_template_faces,
    correspondence_field,
    decimated_faces,
    farthest_point_sampling,
)
from model.baselines.toch.fit import fit_pose, hand_joints, posed_points, skinned_basis
from model.baselines.toch.net import TochNet, build, field_loss
from model.sensor_inputs import Scene
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.geometry.sensors import ObjectPoints
from pipeline.hand.layer import HandModel, load_hand_model

R = 0.02   # the "hand": a sphere of radius 2 cm


def _sphere_hits(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Distance along +z from points (N,3) to the sphere's lower surface (nan: miss), analytic."""
    rho2 = ((points[:, :2] - centre[:2]) ** 2).sum(-1)
    return np.where(rho2 < R ** 2, centre[2] - np.sqrt(np.maximum(R ** 2 - rho2, 0)) - points[:, 2], np.nan)


def test_field_matches_analytic_sphere():
    sphere = trimesh.creation.icosphere(5, 1.0)
    template = sphere.vertices.copy()                                    # unit sphere: corr = direction
    points = np.array([[0, 0, 0], [0.01, 0, 0], [0.015, 0.005, 0], [0.05, 0, 0], [0, 0, 0.04]], float)
    normals = np.tile([0, 0, 1.0], (len(points), 1))
    centres = np.array([[0, 0, 0.05], [0.005, 0, 0.03], [0, 0, 0.3]])   # frame 2: beyond 0.1 m
    hands = np.stack([c + R * sphere.vertices for c in centres])
    f = correspondence_field(None, points, normals, hands, sphere.faces, template, max_dist=0.1)
    assert f.shape == (3, 5, 5)
    for k, c in enumerate(centres):
        t = _sphere_hits(points, c)
        inside = np.linalg.norm(points - c, axis=1) < R
        # inside: the ray along -z to the sphere's lower surface from inside, dist negative
        t_in = c[2] - np.sqrt(np.maximum(R ** 2 - ((points[:, :2] - c[:2]) ** 2).sum(-1), 0)) - points[:, 2]
        expect = np.where(inside, t_in, t)
        valid = np.isfinite(expect) & (np.abs(expect) <= 0.1)
        np.testing.assert_array_equal(f[k, :, 0] > 0.5, valid)
        np.testing.assert_allclose(f[k, valid, 1], expect[valid], atol=2e-4)
        hit = points[valid] + expect[valid, None] * normals[valid]
        np.testing.assert_allclose(f[k, valid, 2:], (hit - c) / R, atol=0.02)
        assert (f[k, ~valid] == 0).all()
    assert f[0, 4, 1] < 0 and f[1, 4, 1] < 0                             # the point at z=4 cm is inside both


def test_field_on_a_decimated_mesh_in_the_world_frame():
    """Rays cast on a decimated sphere (its vertices a subset of the template's), the hand given
    in the world with the object's pose: the analytic answers within the coarse mesh's error."""
    sphere = trimesh.creation.icosphere(4, 1.0)                         # 5120 faces
    coarse = decimated_faces(sphere.vertices, sphere.faces, 600)
    assert 500 <= len(coarse) <= 600 and set(np.unique(coarse)) <= set(range(len(sphere.vertices)))
    assert trimesh.Trimesh(sphere.vertices, coarse, process=False).is_watertight
    assert np.array_equal(coarse, decimated_faces(sphere.vertices, sphere.faces, 600))   # deterministic
    assert np.array_equal(decimated_faces(sphere.vertices, sphere.faces, 0), sphere.faces)
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(-0.012, 0.012, (40, 2)), np.zeros(40)])
    normals = np.tile([0, 0, 1.0], (40, 1))
    centre = np.array([0.002, -0.001, 0.05])                            # object frame
    rot = axis_angle_to_matrix(np.array([[0.3, -0.5, 1.1]]))
    transl = np.array([[0.2, -0.1, 0.4]])
    world = (centre + R * sphere.vertices) @ rot[0].T + transl          # the hand in the world
    f = correspondence_field(None, points, normals, world[None], coarse, sphere.vertices, 0.1, rot, transl)
    expect = _sphere_hits(points, centre)
    valid = f[0, :, 0] > 0.5
    assert valid.sum() >= 30 and np.isfinite(expect[valid]).all()
    np.testing.assert_allclose(f[0, valid, 1], expect[valid], atol=1.5e-3)   # the coarse mesh: within 1.5 mm
    hit = points[valid] + expect[valid, None] * normals[valid]
    np.testing.assert_allclose(f[0, valid, 2:], (hit - centre) / R, atol=0.08)


def test_field_drops_rays_that_meet_the_object_first():
    sphere = trimesh.creation.icosphere(4, 1.0)
    points, normals = np.array([[0, 0, 0], [0.01, 0, 0]], float), np.array([[0, 0, 1.0], [0, 0, 1.0]])
    hands = (np.array([0, 0, 0.06]) + R * sphere.vertices)[None]
    blocker = trimesh.creation.box((0.004, 0.004, 0.004))              # a small box 2 cm above point 0 only
    blocker.apply_translation([0, 0, 0.02])
    free = correspondence_field(None, points, normals, hands, sphere.faces, sphere.vertices)
    blocked = correspondence_field(blocker, points, normals, hands, sphere.faces, sphere.vertices)
    assert free[0, :, 0].tolist() == [1, 1]
    assert blocked[0, :, 0].tolist() == [0, 1]
    np.testing.assert_array_equal(blocked[0, 1], free[0, 1])


def test_farthest_points_and_template_projection():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3))
    idx = farthest_point_sampling(pts, 20)
    assert len(set(idx.tolist())) == 20 and np.array_equal(idx, farthest_point_sampling(pts, 20))
    d = np.linalg.norm(pts[:, None] - pts[idx][None], axis=-1).min(1)
    assert d.max() < np.linalg.norm(pts[:, None] - pts[:20][None], axis=-1).min(1).max()   # better cover than any 20
    box = trimesh.creation.box((0.1, 0.2, 0.3))
    surf = trimesh.sample.sample_surface(box, 50, seed=1)[0]
    centre = (box.vertices.min(0) + box.vertices.max(0)) / 2
    scale = np.linalg.norm(box.vertices - centre, axis=1).max()
    vids, bary = closest_template_faces(box.vertices, box.faces, (surf - centre) / scale)
    back = (bary[..., None] * box.vertices[vids]).sum(1)
    np.testing.assert_allclose(back, surf, atol=1e-5)
    assert (bary > -1e-6).all()


@pytest.fixture(scope="module")
def hand(request):
    """The default open hand: the built file when the repo has it, else built here."""
    path = Path(__file__).resolve().parents[1] / "data/hand/open_hand_right.pkl"
    return load_hand_model(path) if path.is_file() else HandModel(request.getfixturevalue("open_hand"))


def test_posed_points_and_fit_recover_a_known_pose(hand, one_torch_thread):
    rng = np.random.default_rng(0)
    n, k = 3, 150
    go = rng.normal(size=(n, 3))
    pose = rng.normal(scale=0.25, size=(n, 45))
    wrist = rng.normal(scale=0.1, size=(n, 3))
    betas = rng.normal(scale=0.5, size=10)
    rot = axis_angle_to_matrix(go)
    faces = hand.faces.numpy()[rng.integers(0, len(hand.faces), (n, k))]
    bary = rng.dirichlet([1, 1, 1], (n, k))
    # reference: the layer itself (pose correctives off), joint 0 put at the wrist
    ref = HandModel.__new__(HandModel)
    ref.__dict__ = {**hand.__dict__, "_buffers": dict(hand._buffers)}
    ref._buffers["posedirs"] = torch.zeros_like(hand.posedirs)
    b = torch.as_tensor(betas, dtype=torch.float32)
    v_shaped = hand.v_template + torch.einsum("vcs,s->vc", hand.shapedirs, b)
    transl = torch.as_tensor(wrist, dtype=torch.float32) - hand.j_regressor[0] @ v_shaped
    out = ref(torch.as_tensor(go, dtype=torch.float32), torch.as_tensor(pose, dtype=torch.float32), b.expand(n, 10), transl)
    np.testing.assert_allclose(out.joints[:, 0].numpy(), wrist, atol=1e-6)
    expect = (out.vertices[torch.arange(n)[:, None, None], torch.as_tensor(faces)]
              * torch.as_tensor(bary, dtype=torch.float32)[..., None]).sum(2)
    a, u = skinned_basis(hand, torch.as_tensor(faces), torch.as_tensor(bary, dtype=torch.float32), v_shaped)
    got = posed_points(hand, torch.as_tensor(rot, dtype=torch.float32), torch.as_tensor(wrist, dtype=torch.float32),
                       torch.as_tensor(pose, dtype=torch.float32), a, u, v_shaped)
    np.testing.assert_allclose(got.numpy(), expect.numpy(), atol=1e-6)
    np.testing.assert_allclose(hand_joints(hand, rot, wrist, pose, betas), out.joints.numpy(), atol=1e-6)
    # the fit from the flat hand reaches the pose's joints (its correspondences are exact)
    frame = np.repeat(np.arange(n), k)
    fitted, _ = fit_pose(hand, rot, wrist, frame, faces.reshape(-1, 3), bary.reshape(-1, 3),
                         expect.reshape(-1, 3).numpy(), np.zeros(45), steps=150, lr=0.05, w_smooth=0, w_prior=0,
                         betas=betas)
    start = np.linalg.norm(hand_joints(hand, rot, wrist, np.zeros((n, 45)), betas) - out.joints.numpy(), axis=-1).mean()
    err = np.linalg.norm(hand_joints(hand, rot, wrist, fitted, betas) - out.joints.numpy(), axis=-1).mean()
    assert start > 0.01 and err < 0.002


def test_network_shapes_and_rebuild():
    torch.manual_seed(0)
    net = TochNet(11, (8, 16), 16, 8, 8, (16, 8))
    x, geom = torch.randn(2, 7, 20, 11), torch.randn(2, 20, 6)
    out = net(x, geom)
    assert out.shape == (2, 7, 20, 5)
    again = build(net.config)
    again.load_state_dict(net.state_dict())
    torch.testing.assert_close(again(x, geom), out)
    # a permutation of the points permutes the output (point blocks are shared, pooling symmetric)
    perm = torch.randperm(20)
    torch.testing.assert_close(net(x[:, :, perm], geom[:, perm]), out[:, :, perm], atol=1e-5, rtol=1e-5)
    wide = TochNet(17, (8, 16), 16, 8, 8, (16, 8), input_skip=True, residual=True)   # + points in the wrist frame
    x17 = torch.randn(2, 7, 20, 17)
    assert wide(x17, geom).shape == (2, 7, 20, 5)
    with torch.no_grad():
        wide.head.weight.normal_()
    y = x17.clone()
    y[..., 11:] += 1
    assert not torch.allclose(wide(y, geom), wide(x17, geom))          # the decoder sees the extra channels


def test_residual_network_starts_at_the_input_field():
    torch.manual_seed(0)
    net = TochNet(11, (8, 16), 16, 8, 8, (16, 8), input_skip=True, residual=True)
    x, geom = torch.randn(2, 7, 20, 11), torch.randn(2, 20, 6)
    x[..., 3] = (torch.rand(2, 7, 20) > 0.5).float()                    # input mask
    out = net(x, geom)
    hit = x[..., 3] > 0.5
    torch.testing.assert_close(out[..., 1:][hit], x[..., 4:8][hit])      # corr, dist x10 of the input
    assert (out[..., 1:][~hit] == 0).all() and (out[..., 0] == 0).all()
    with torch.no_grad():
        net.head.bias.fill_(0.5)
    torch.testing.assert_close(net(x, geom)[..., 1:][hit], x[..., 4:8][hit] + 0.5)


def test_points_in_the_wrist_frame():
    """A point 1 cm along the object's x, the object 5 cm along the world's y, the wrist at
    the world's origin turned 90 degrees about z: the point sits at (5, -1, 0) cm in the
    wrist's frame, its normal (object x) along the wrist's -y."""
    quarter = axis_angle_to_matrix(np.array([[0, 0, np.pi / 2]]))
    scene = SimpleNamespace(data=SimpleNamespace(scene=Scene(np.zeros((1, 3)), quarter, np.eye(3)[None],
                                                             np.array([[0, 0.05, 0]]))))
    local = toch.wrist_frame_points(scene, np.array([[0.01, 0, 0]]), np.array([[1.0, 0, 0]]))
    assert local.shape == (1, 1, 6)
    np.testing.assert_allclose(local[0, 0], [0.5, -0.1, 0, 0, -1, 0], atol=1e-6)   # position x 10


def test_field_loss_terms():
    target = torch.zeros(1, 2, 4, 5)
    target[0, 0, :2, 0] = 1
    target[0, 0, :2, 1] = torch.tensor([0.01, 0.03])
    target[0, 0, :2, 2:] = 0.5
    out = torch.zeros(1, 2, 4, 5)
    out[..., 0] = torch.where(target[..., 0] > 0, 20.0, -20.0)
    out[..., 1:4], out[..., 4] = target[..., 2:], 10 * target[..., 1]
    assert field_loss(out, target).item() < 1e-6
    out[0, 0, 0, 4] += 1.0                                              # dist x10 off by 1 at the closer contact
    w = torch.softmax(-torch.tensor([0.1, 0.3]), 0)[0]
    assert field_loss(out, target).item() == pytest.approx(5 * w.item(), rel=1e-4)


def _synthetic_scene(hand: HandModel, split: str, frames: int = 32, seed: int = 0):
    """A box on a table and a hand that closes while its palm stays over the box."""
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    pts, face = trimesh.sample.sample_surface(box, 2000, seed=seed)
    points = ObjectPoints(pts, box.face_normals[face])
    s = np.linspace(0, 1, frames)[:, None]
    hand_pose = s * np.tile([0, 0, 0.5], 15)[None] + rng.normal(scale=0.02, size=(frames, 45))
    go = np.zeros((frames, 3))
    rest = hand.v_template.double().numpy()
    rest0 = (hand.j_regressor[0] @ hand.v_template).double().numpy()
    above = np.array([0, 0, 0.035]) - np.array([*rest.mean(0)[:2], rest[:, 2].min()])   # hand 5 mm over the top
    wrist = rest0 + above + 0.002 * rng.normal(size=(frames, 3))
    eye = np.tile(np.eye(3), (frames, 1, 1))
    scene = Scene(wrist, axis_angle_to_matrix(go), eye, np.zeros((frames, 3)))
    data = SimpleNamespace(scene=scene, hand_pose=hand_pose, global_orient=go, transl=wrist - rest0,
                           joints_local=None, traj=np.zeros((frames, 252)))
    seq = pd.Series({"sequence": f"syn/{split}/{seed}", "split": split,
                     "hand_template": hand.v_template.double().numpy().reshape(-1)})
    return SimpleNamespace(seq=seq, data=data, mesh=box, points=points, name=seq["sequence"], num_frames=frames)


def test_end_to_end_tiny(hand, tmp_path, one_torch_thread):
    p = toch.Params(n_points=48, enc_widths=(8, 16), gru_hidden=16, latent=8, dec_hidden=8, dec_widths=(16, 8),
                    epochs=16, t0=16, batch_size=2, lr=5e-3, window=16, train_stride=4, fit_steps=10)
    train = [_synthetic_scene(hand, "train", seed=0)]
    val = [_synthetic_scene(hand, "val", seed=5)]
    feats = [toch.extract(s, hand, p) for s in train]
    assert set(feats[0]) == {"input", "target"} and feats[0]["input"].shape == (32, 48, 5)
    assert set(toch.extract(val[0], hand, p)) == {"input"}
    assert feats[0]["target"][..., 0].sum() > 0 and feats[0]["input"][..., 0].sum() > 0
    data = SimpleNamespace(hand=hand, train=list(zip(train, feats)), val=[(val[0], toch.extract(val[0], hand, p))])
    model, history = toch.train(data, p, tmp_path / "run", tmp_path / "live")
    losses = [h["train/loss"] for h in history]
    assert len(losses) == 16 and losses[-1] < 0.7 * losses[0]
    again = toch.build(model.config)
    again.load_state_dict(model.state_dict())
    torch.testing.assert_close(again.mean_pose, model.mean_pose)
    joints = toch.predict(again.eval(), val[0], data.val[0][1], hand, p)
    assert joints.shape == (32, 21, 3) and np.isfinite(joints).all()
    np.testing.assert_allclose(joints[:, 0], val[0].data.scene.wrist_pos, atol=1e-5)   # the wrist is kept
