"""The GEARS networks: shapes, pooling, invariances and the displacement frames."""

from __future__ import annotations

import math

import numpy as np

import pytest
import torch

from model.disp_net import (JointDisplacementNet, parent_frame_offsets, positional_encoding_2d,
                            template_joints)
from model.init_net import JointInitNet, trajectory_length_mask
from model.model_inputs import TRAJECTORY_FEATURE, file_sha256
from model.model_io import ModelFileError, load_model, model_record, save_model
from model.profiles import disp_net_profile, init_net_profile
from model.training import start_at_mean_pose
from model.pointnet import JointPointNet, ObjectEncoder
from pipeline.geometry.trajectory_feature import trajectory_features
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.kinematic_tree import CHILD_21, PARENTS_21
from pipeline.hand.layer import HandModel
from pipeline.hand.lbs import forward_kinematics
from tests.oracle_models import oracle_inputs

SMALL_DISP = dict(point_widths=(16, 32, 16), embed_widths=(16, 16), heads=2, blocks=1, ffn=32, dropout=0.0)


@pytest.fixture(scope="module")
def template(open_hand):
    return template_joints(HandModel(open_hand))


def _sphere_batch(b=2, t=5, k=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    sphere = torch.randn(b, t, 21, k, 6, generator=g) * 0.01
    mask = torch.rand(b, t, 21, k, generator=g) > 0.4
    return sphere, mask


def _twist_free_fk(template, batch, seed):
    """Joints (B,21,3) from random twist-free local rotations (root = identity) and the
    global rotations (B,21,3,3) FK gives them."""
    g = torch.Generator().manual_seed(seed)
    aa = torch.zeros(batch, 21, 3)
    for k in range(1, 16):
        bone = template[CHILD_21[k - 1]] - template[k]
        bone = bone / bone.norm()
        r = torch.randn(batch, 3, generator=g)
        perp = r - (r @ bone)[:, None] * bone
        aa[:, k] = perp / perp.norm(dim=1, keepdim=True) * torch.empty(batch, 1).uniform_(-1.0, 1.0, generator=g)
    frames = forward_kinematics(axis_angle_to_matrix(aa), template.expand(batch, -1, -1), PARENTS_21)
    return frames[..., :3, 3], frames[..., :3, :3]


def test_joint_pointnet_is_the_mean_of_the_valid_points_features():
    """Against the dense reference: every point through the MLP with its mask channel,
    then the plain mean over the valid ones."""
    net = JointPointNet((8, 16, 16))
    points, mask = _sphere_batch(1, 2, 6)
    out = net(points, mask)
    with torch.no_grad():
        dense = net.point_mlp(torch.cat([points, mask[..., None].float()], -1))
    for t in range(2):
        for j in range(21):
            m = mask[0, t, j]
            expected = dense[0, t, j][m].mean(0) if m.any() else torch.zeros(16)
            assert torch.allclose(out[0, t, j], expected, atol=1e-6)


def test_joint_pointnet_ignores_masked_points_and_empty_set_is_zero():
    net = JointPointNet((8, 16, 16))
    points, mask = _sphere_batch()
    out = net(points, mask)
    assert out.shape == (2, 5, 21, 16)
    changed = torch.where(mask[..., None], points, torch.randn_like(points) * 5)
    assert torch.allclose(net(changed, mask), out, atol=1e-6)
    mask[0, 1, 3] = False
    out = net(points, mask)
    assert torch.equal(out[0, 1, 3], torch.zeros(16))
    assert out[0, 1, 4].abs().sum() > 0


def test_pointnets_are_permutation_invariant():
    points, mask = _sphere_batch()
    perm = torch.randperm(points.shape[-2], generator=torch.Generator().manual_seed(1))
    joint_net = JointPointNet((8, 16, 16))
    assert torch.allclose(joint_net(points[..., perm, :], mask[..., perm]), joint_net(points, mask), atol=1e-6)
    cube = torch.randn(3, 4, 50, 6)
    enc = ObjectEncoder((8, 16), 12)
    assert torch.allclose(enc(cube[..., torch.randperm(50), :]), enc(cube), atol=1e-6)


def test_object_encoder_zeroes_invalid_frames():
    enc = ObjectEncoder((8, 16), 12)
    cube = torch.randn(2, 3, 40, 6)
    valid = torch.tensor([[True, False, True], [False, True, True]])
    out = enc(cube, valid)
    assert out.shape == (2, 3, 12)
    zero_response = enc(torch.zeros(1, 40, 6))[0]
    assert torch.allclose(out[0, 1], zero_response) and torch.allclose(out[1, 0], zero_response)
    assert torch.allclose(out[0, 0], enc(cube[0, 0][None])[0])


def test_init_net_shapes_and_fixed_wrist():
    net = JointInitNet(**init_net_profile("default"))
    out = net(torch.randn(2, 6, 252), torch.randn(2, 6, 64, 6), torch.ones(2, 6, dtype=torch.bool))
    assert out.shape == (2, 6, 21, 3)
    assert torch.equal(out[..., 0, :], torch.zeros(2, 6, 3))
    assert out[..., 1:, :].abs().sum() > 0


def test_init_net_length_scale_is_a_change_of_units():
    """Same weights, length_scale times c, cube points and the trajectory's length channels
    times c (normals and rotations kept): the joints come out times c."""
    torch.manual_seed(0)
    net = JointInitNet(**init_net_profile("default")).eval()
    c = 2.5
    big = JointInitNet(**{**init_net_profile("default"), "length_scale": net.length_scale * c}).eval()
    big.load_state_dict(net.state_dict())
    traj, cube = torch.randn(2, 4, 252) * 0.1, torch.randn(2, 4, 32, 6) * 0.05
    valid = torch.ones(2, 4, dtype=torch.bool)
    mask = trajectory_length_mask()
    traj_big = torch.where(mask, traj * c, traj)
    cube_big = torch.cat([cube[..., :3] * c, cube[..., 3:]], -1)
    assert torch.allclose(big(traj_big, cube_big, valid), net(traj, cube, valid) * c, atol=1e-5)


def test_trajectory_length_mask_matches_the_feature():
    """Scaling the world (wrist path and nearest points) by c scales exactly the masked
    channels of pipeline.geometry.trajectory_feature.trajectory_features."""
    g = torch.Generator().manual_seed(1)
    pos, near = torch.randn(40, 3, generator=g).numpy(), torch.randn(40, 3, generator=g).numpy()
    rot = axis_angle_to_matrix(torch.randn(40, 3, generator=g)).numpy()
    f1, f2 = trajectory_features(pos, rot, near), trajectory_features(3 * pos, rot, 3 * near)
    mask = trajectory_length_mask().numpy()
    assert mask.sum() == 126
    assert np.allclose(f2[:, mask], 3 * f1[:, mask], atol=1e-5) and np.allclose(f2[:, ~mask], f1[:, ~mask], atol=1e-6)
    assert np.abs(f1[:, mask]).max() > 0.1


def test_start_at_mean_pose_outputs_the_given_joints():
    joints = torch.randn(21, 3).numpy() * 0.05
    joints[0] = 0
    net = JointInitNet(**init_net_profile("default")).eval()
    start_at_mean_pose(net, joints, weight_scale=0.0)
    out = net(torch.randn(1, 3, 252), torch.randn(1, 3, 16, 6), torch.ones(1, 3, dtype=torch.bool))
    assert torch.allclose(out, torch.as_tensor(joints, dtype=torch.float32).expand(1, 3, 21, 3), atol=1e-6)


def test_positional_encoding_known_values():
    pe = positional_encoding_2d(7, 21, 8)
    assert pe.shape == (7, 21, 8)
    # time half: sin/cos(t * 10000^(-2i/4)); joint half: the same of the joint index
    assert torch.allclose(pe[3, 5, 0], torch.tensor(math.sin(3.0)))
    assert torch.allclose(pe[3, 5, 1], torch.tensor(math.cos(3.0)))
    assert torch.allclose(pe[3, 5, 2], torch.tensor(math.sin(3.0 / 100.0)))
    assert torch.allclose(pe[3, 5, 4], torch.tensor(math.sin(5.0)))
    assert torch.allclose(pe[3, 5, 7], torch.tensor(math.cos(5.0 / 100.0)))


def test_parent_frame_offsets_are_rest_bones_scaled(template):
    joints, rot = _twist_free_fk(template, 4, seed=3)
    offsets = parent_frame_offsets(joints, rot)
    assert torch.equal(offsets[:, 0], torch.zeros(4, 3))
    # FK from the template keeps bone lengths: the offset is the template bone itself
    bones = template[1:] - template[list(PARENTS_21[1:])]
    assert torch.allclose(offsets[:, 1:], bones.expand(4, -1, -1), atol=1e-6)


@pytest.mark.parametrize("use_attention", [True, False])
def test_disp_net_shapes(template, use_attention):
    net = JointDisplacementNet(template, **{**SMALL_DISP, "use_attention": use_attention})
    init = _twist_free_fk(template, 2 * 5, seed=0)[0].reshape(2, 5, 21, 3)
    out = net(init, *_sphere_batch())
    assert out.joints.shape == (2, 5, 21, 3) and out.displacement.shape == (2, 5, 21, 3)
    assert torch.equal(out.displacement[..., 0, :], torch.zeros(2, 5, 3))
    assert torch.allclose(out.joints, init + out.displacement)


def test_disp_net_default_and_paper_profiles_build(template):
    for name in ("default", "paper"):
        net = JointDisplacementNet(template, **disp_net_profile(name))
        init = _twist_free_fk(template, 3, seed=1)[0].reshape(1, 3, 21, 3)
        assert net(init, *_sphere_batch(1, 3, 8)).joints.shape == (1, 3, 21, 3)


def test_displacement_is_rotated_back_by_the_parent_rotation(template):
    """Zero point features and a hand-set output Linear (d̄_k = v network units for every
    joint): joint k moves by G_pa(k) v length_scale, G from forward kinematics of the known
    local rotations."""
    net = JointDisplacementNet(template, **{**SMALL_DISP, "use_sensor": False}).eval()
    v = torch.tensor([0.003, -0.002, 0.005])
    with torch.no_grad():
        net.out.weight.zero_()
        net.out.bias.copy_(v)
    joints, rot = _twist_free_fk(template, 6, seed=2)
    init = joints.reshape(2, 3, 21, 3)
    sphere, mask = _sphere_batch(2, 3)
    out = net(init, sphere, mask)
    expected = (rot[:, list(PARENTS_21[1:])] @ v).reshape(2, 3, 20, 3) * net.length_scale
    assert torch.allclose(out.displacement[..., 1:, :], expected, atol=1e-5)
    assert torch.allclose(out.joints[..., 1:, :], init[..., 1:, :] + expected, atol=1e-5)
    assert torch.equal(out.joints[..., 0, :], init[..., 0, :])


def test_length_scale_is_a_change_of_units(template):
    """Inputs, embeddings and output all pass through length_scale: the same weights with
    the scale multiplied by c, fed the hand and the sensor points scaled by c (normals
    kept), give the displacement scaled by c. Fails if any length skips the scaling."""
    torch.manual_seed(0)
    net = JointDisplacementNet(template, **SMALL_DISP).eval()
    c = 3.0
    big = JointDisplacementNet(template * c, **{**SMALL_DISP, "length_scale": net.length_scale * c}).eval()
    big.load_state_dict(net.state_dict())
    init = _twist_free_fk(template, 6, seed=6)[0].reshape(2, 3, 21, 3)
    sphere, mask = _sphere_batch(2, 3)
    scaled = torch.cat([sphere[..., :3] * c, sphere[..., 3:]], -1)
    out, out_big = net(init, sphere, mask), big(init * c, scaled, mask)
    assert out.displacement.abs().max() > 1e-4
    assert torch.allclose(out_big.displacement, out.displacement * c, atol=1e-6)
    with pytest.raises(ValueError, match="length_scale"):
        JointDisplacementNet(template, length_scale=0.0)


def test_sensor_off_equals_empty_sensor(template):
    torch.manual_seed(0)
    net = JointDisplacementNet(template, **SMALL_DISP).eval()
    off = JointDisplacementNet(template, **{**SMALL_DISP, "use_sensor": False}).eval()
    off.load_state_dict(net.state_dict())
    init = _twist_free_fk(template, 6, seed=4)[0].reshape(2, 3, 21, 3)
    sphere, mask = _sphere_batch(2, 3)
    empty = net(init, sphere, torch.zeros_like(mask)).joints
    assert torch.allclose(off(init, sphere, mask).joints, empty, atol=1e-6)
    assert not torch.allclose(net(init, sphere, mask).joints, empty, atol=1e-6)


def test_model_file_round_trip(template, tmp_path, open_hand_path):
    """save -> load gives the network and the record of what it was trained on."""
    net = JointDisplacementNet(template, **{**SMALL_DISP, "use_attention": False}).eval()
    inputs = oracle_inputs(net, open_hand_path, fps=25.0, sample_points=4096, sample_seed=3, sphere_k=40)
    saved = load_model(save_model(net, tmp_path / "disp.pt", inputs))
    assert type(saved.net) is JointDisplacementNet and saved.net.config == net.config
    assert saved.inputs == inputs and saved.path == tmp_path / "disp.pt"
    assert (saved.inputs.fps, saved.inputs.sphere_radius, saved.inputs.sphere_k) == (25.0, 0.025, 40)
    assert saved.inputs.length_scale == net.length_scale and saved.inputs.hand_sha256 == file_sha256(open_hand_path)
    init = _twist_free_fk(template, 3, seed=5)[0].reshape(1, 3, 21, 3)
    batch = _sphere_batch(1, 3)
    assert torch.equal(saved.net(init, *batch).joints, net(init, *batch).joints)
    init_net = JointInitNet(**init_net_profile("default")).eval()
    init_inputs = oracle_inputs(init_net, open_hand_path, center=(-0.08, -0.01, 0.02), cube_points=96)
    saved = load_model(save_model(init_net, tmp_path / "init.pt", init_inputs))
    assert saved.net.config == init_net.config and saved.inputs == init_inputs
    assert saved.inputs.cube.center == (-0.08, -0.01, 0.02) and saved.inputs.cube.points == 96
    assert saved.inputs.trajectory_feature == TRAJECTORY_FEATURE and TRAJECTORY_FEATURE["dim"] == 252


def test_the_same_weights_give_the_same_file_bytes(template, tmp_path, open_hand_path):
    """The file's bytes depend on the weights and record alone (not on the temporary name of
    the atomic write), so DVC sees a retrained but identical model as unchanged."""
    net = JointDisplacementNet(template, **SMALL_DISP).eval()
    inputs = oracle_inputs(net, open_hand_path)
    a = save_model(net, tmp_path / "a" / "disp.pt", inputs).read_bytes()
    b = save_model(net, tmp_path / "b" / "other_name.pt", inputs).read_bytes()
    assert a == b
    assert save_model(net, tmp_path / "k.pt", oracle_inputs(net, open_hand_path, sphere_k=65)).read_bytes() != a
    with torch.no_grad():
        net.out.bias.add_(1e-3)
    assert save_model(net, tmp_path / "c.pt", inputs).read_bytes() != a


def test_a_model_file_without_its_training_inputs_is_refused(template, tmp_path, open_hand_path):
    """Files of the old format (kind, config and weights only) say to retrain."""
    for net in (JointDisplacementNet(template, **SMALL_DISP), JointInitNet(**init_net_profile("default"))):
        record = model_record(net, oracle_inputs(net, open_hand_path))
        del record["inputs"]
        torch.save(record, tmp_path / "old.pt")
        with pytest.raises(ModelFileError, match=r"old\.pt: an old model file .*retrain it"):
            load_model(tmp_path / "old.pt")


def test_model_file_errors(tmp_path, open_hand_path):
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelFileError, match="bad.pt"):
        load_model(bad)
    inputs = oracle_inputs(JointInitNet(**init_net_profile("default")), open_hand_path).to_dict()
    torch.save({"kind": "Nope", "config": {}, "state_dict": {}, "inputs": inputs}, tmp_path / "kind.pt")
    with pytest.raises(ModelFileError, match="unknown model kind"):
        load_model(tmp_path / "kind.pt")


def _init_batch(b=2, t=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, t, 252, generator=g) * 0.1, torch.randn(b, t, 32, 6, generator=g) * 0.05,
            torch.ones(b, t, dtype=torch.bool))


def test_init_net_shape_input_reads_beta_and_unknown_is_zeros():
    torch.manual_seed(0)
    net = JointInitNet(**{**init_net_profile("default"), "dropout": 0.0}, shape_dim=10).eval()
    x = _init_batch()
    betas = torch.tensor([[1.5, -2.0, 0.5, 0, 0, 0, 0, 0, 0, 0], [-1.0, 0.3, 0, 0, 0, 0, 0, 0, 0, 2.0]])
    unknown = net(*x)
    assert torch.equal(unknown, net(*x, torch.zeros(2, 10)))
    shaped = net(*x, betas)
    assert (shaped - unknown)[..., 1:, :].abs().amax() > 1e-4       # the shape moves the joints
    assert torch.equal(shaped[1:], net(*(v[1:] for v in x), betas[1:]))   # each sequence its own beta
    assert torch.equal(shaped[..., 0, :], torch.zeros(2, 4, 3))
    with pytest.raises(ValueError, match=r"betas must have shape \(2, 10\)"):
        net(*x, torch.zeros(2, 9))
    # in training, shape_dropout 1 feeds every sequence zeros: the unknown shape's output
    drop = JointInitNet(**{**init_net_profile("default"), "dropout": 0.0}, shape_dim=10, shape_dropout=1.0)
    drop.load_state_dict(net.state_dict())
    assert torch.equal(drop.train()(*x, betas), unknown)
    assert torch.equal(drop.eval()(*x, betas), shaped)


def test_a_shape_blind_init_net_ignores_beta_and_records_no_shape():
    torch.manual_seed(0)
    net = JointInitNet(**init_net_profile("default")).eval()
    x = _init_batch()
    assert torch.equal(net(*x), net(*x, torch.ones(2, 10)))
    assert "shape_dim" not in net.config and net.head[0].in_features == 64 + 252
    torch.manual_seed(0)
    shaped = JointInitNet(**init_net_profile("default"), shape_dim=10, shape_dropout=0.25)
    assert shaped.config["shape_dim"] == 10 and shaped.config["shape_dropout"] == 0.25
    assert shaped.head[0].in_features == 64 + 252 + 10
    with pytest.raises(ValueError, match="shape_dropout"):
        JointInitNet(shape_dim=10, shape_dropout=1.5)


def test_a_shape_reading_init_net_round_trips_through_its_model_file(tmp_path, open_hand_path):
    torch.manual_seed(3)
    net = JointInitNet(**init_net_profile("default"), shape_dim=10).eval()
    saved = load_model(save_model(net, tmp_path / "init.pt", oracle_inputs(net, open_hand_path)))
    assert saved.net.shape_dim == 10 and saved.net.config == net.config
    x, betas = _init_batch(), torch.randn(2, 10)
    assert torch.equal(saved.net(*x, betas), net(*x, betas))


def test_segment_betas_recover_the_shape_each_template_was_made_with(open_hand):
    import pandas as pd

    from model.dataset import segment_betas

    hand = HandModel(open_hand)
    rng = np.random.default_rng(4)
    truth = rng.normal(0, 1.5, (3, hand.num_betas))
    dirs = hand.shapedirs.double().numpy()
    templates = [(hand.v_template.double().numpy() + dirs @ b).reshape(-1) for b in truth]
    seqs = pd.DataFrame({"hand_template": [templates[0], templates[1], templates[0], templates[2]]})
    got = segment_betas(hand, seqs)
    assert got.shape == (4, hand.num_betas) and got.dtype == np.float32
    np.testing.assert_allclose(got, truth[[0, 1, 0, 2]], atol=1e-3)


def test_run_init_net_feeds_the_shape_to_a_shape_reading_initializer_in_every_chunk():
    from model.network_runners import run_init_net

    torch.manual_seed(1)
    net = JointInitNet(**init_net_profile("default"), shape_dim=10).eval()
    traj, cube, valid = (v[0].numpy() for v in _init_batch(1, 7, seed=2))
    betas = np.linspace(-2.0, 2.0, 10)
    with torch.no_grad():
        direct = net(*(torch.as_tensor(v)[None] for v in (traj, cube, valid)),
                     torch.as_tensor(betas, dtype=torch.float32)[None])[0].numpy()
    np.testing.assert_allclose(run_init_net(net, traj, cube, valid, chunk_frames=3, betas=betas), direct, atol=1e-6)
    assert np.abs(run_init_net(net, traj, cube, valid, betas=None) - direct).max() > 1e-4
    with pytest.raises(ValueError, match="reads 10"):
        run_init_net(net, traj, cube, valid, betas=np.zeros(9))
    blind = JointInitNet(**init_net_profile("default")).eval()
    np.testing.assert_array_equal(run_init_net(blind, traj, cube, valid, betas=betas),
                                  run_init_net(blind, traj, cube, valid))
