"""The open hand model meets its anatomical, topological and rigging requirements."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import torch
import trimesh

from pipeline.hand.layer import HandModel
from pipeline.hand.measure import hand_length, palm_width
from pipeline.hand.model_file import write_hand_model
from pipeline.hand.open_hand.build import build_open_hand
from pipeline.hand.open_hand.design import default_digits
from pipeline.hand.open_hand.shape_space import SHAPE_COMPONENTS, group_weights, shape_displacements
from pipeline.hand.pose_space import hand_axes, named_pose


def _pose(data, betas=None, hand_pose=None):
    model = HandModel(data, dtype=torch.float64)
    b = None if betas is None else torch.as_tensor(betas, dtype=torch.float64)[None]
    hp = torch.zeros(1, 45, dtype=torch.float64) if hand_pose is None else torch.as_tensor(hand_pose)[None]
    out = model(torch.zeros(1, 3, dtype=torch.float64), hp, betas=b)
    return out.vertices[0].numpy(), out.joints[0].numpy()


def _o3d(v, f):
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))


def test_size_matches_an_adult_hand(open_hand):
    v, j = _pose(open_hand)
    assert 0.17 <= hand_length(j) <= 0.20
    assert 0.075 <= palm_width(v, open_hand.weights, j) <= 0.095
    assert 700 <= open_hand.num_vertices <= 3000


def test_closed_manifold_watertight_no_self_intersection(open_hand):
    v, f = open_hand.v_template, open_hand.faces
    mesh = _o3d(v, f)
    assert mesh.is_watertight() and mesh.is_edge_manifold() and mesh.is_vertex_manifold()
    assert not mesh.is_self_intersecting()
    tm = trimesh.Trimesh(v, f, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert tm.euler_number == 2  # one closed sphere-like surface: sealed at the wrist


def test_rest_pose_flat_hand_with_abducted_thumb(open_hand):
    _, j = _pose(open_hand)
    wrist = j[0]
    along = (j[4] - wrist) / np.linalg.norm(j[4] - wrist)
    for mcp, tip in ((1, 17), (4, 18), (10, 19), (7, 20)):  # flat fingers along the hand axis
        d = (j[tip] - j[mcp]) / np.linalg.norm(j[tip] - j[mcp])
        assert d @ along > np.cos(np.deg2rad(15))
        for k in (mcp + 1, mcp + 2):  # straight: the inner joints lie on the MCP-tip line
            off = (j[k] - j[mcp]) - ((j[k] - j[mcp]) @ d) * d
            assert np.linalg.norm(off) < 2.5e-3  # the tip is a surface vertex, ~1.5 mm off-axis
    thumb = (j[16] - j[13]) / np.linalg.norm(j[16] - j[13])
    angle = np.degrees(np.arccos(thumb @ along))
    assert 30 < angle < 70  # abducted, as in MANO's rest pose
    # fingertip order across the hand: index, middle, ring, pinky from the thumb side
    across = j[1] - j[7]
    assert (j[17] @ across) > (j[18] @ across) > (j[19] @ across) > (j[20] @ across)


def test_skinning_weights_smooth_and_normalised(open_hand):
    w, f = open_hand.weights, open_hand.faces
    assert (w >= 0).all()
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-12)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    jump = np.abs(w[edges[:, 0]] - w[edges[:, 1]]).max(1)
    assert jump.max() < 0.5 and np.median(jump) < 0.05
    dominant = np.bincount(w.argmax(1), minlength=16)
    assert (dominant >= 10).all()  # every joint drives part of the surface


def test_regressor_reproduces_rest_joints(open_hand):
    reg = open_hand.j_regressor
    np.testing.assert_allclose(reg @ open_hand.v_template, open_hand.joints, atol=1e-9)
    np.testing.assert_allclose(reg.sum(1), 1.0, atol=1e-9)
    assert (reg >= 0).all()


def test_tip_vertices_are_the_fingertips(open_hand):
    v = open_hand.v_template
    digits = default_digits()
    for tip, name in zip(open_hand.tip_vertex_ids, ("thumb", "index", "middle", "ring", "pinky")):
        d = digits[name]
        expected = d.joint_positions()[3]
        assert np.linalg.norm(v[tip] - expected) < 0.003  # within the ~5 mm mesh spacing


def _signed_distance(v, f, points):
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(_o3d(v, f)))
    return scene.compute_signed_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


@pytest.mark.parametrize("component", range(10))
def test_shape_components_keep_joints_inside_and_surface_clean(open_hand, component):
    for sign in (-2.0, 2.0):
        betas = np.zeros(10)
        betas[component] = sign
        v, j = _pose(open_hand, betas)
        inside = _signed_distance(v, open_hand.faces, j[:16])
        assert (inside < 0).all(), (SHAPE_COMPONENTS[component], sign, inside)
        assert not _o3d(v, open_hand.faces).is_self_intersecting()


def _measure(data, betas):
    v, j = _pose(data, betas)
    return {"length": hand_length(j), "palm": palm_width(v, data.weights, j),
            "middle": np.linalg.norm(j[18] - j[4]), "thumb": np.linalg.norm(j[16] - j[13]),
            "pinky": np.linalg.norm(j[20] - j[7]), "index": np.linalg.norm(j[17] - j[1]),
            "ring": np.linalg.norm(j[19] - j[10]), "knuckles": np.linalg.norm(j[1] - j[7]),
            "thick": np.ptp(v[:, 1])}


@pytest.mark.parametrize("component, grows, steady", [
    (0, ["length", "palm", "middle", "thumb"], []),
    (1, ["palm", "knuckles"], ["middle", "thumb"]),
    (2, ["middle", "index", "ring", "pinky", "length"], ["palm", "thumb"]),
    (3, ["thick"], ["length", "middle"]),
    (4, ["thumb"], ["length", "middle", "palm"]),
    (5, ["length"], ["middle", "thumb"]),
    (8, ["index"], ["middle", "thumb"]),
    (9, ["pinky"], ["middle", "index", "thumb"]),
])
def test_shape_components_have_meaning(open_hand, component, grows, steady):
    base = _measure(open_hand, np.zeros(10))
    betas = np.zeros(10)
    betas[component] = 1.0
    changed = _measure(open_hand, betas)
    for key in grows:
        assert changed[key] > base[key] * 1.02, (SHAPE_COMPONENTS[component], key)
    for key in steady:
        assert abs(changed[key] - base[key]) < 0.01 * base[key], (SHAPE_COMPONENTS[component], key)


def test_interior_joints_move_with_the_surface_field(open_hand):
    """PIP/DIP and thumb MCP/IP joints sit inside one digit: the regressed joint must move
    exactly as the shape field at the joint's position."""
    digits = default_digits()
    interior = [d.joints[1] for d in digits.values()] + [d.joints[2] for d in digits.values()]
    groups = group_weights(open_hand.weights, digits)
    for joint in interior:
        digit = next(d for d in digits.values() if joint in d.joints)
        g = np.zeros((1, 6))
        g[0, ("palm", "thumb", "index", "middle", "ring", "pinky").index(digit.name)] = 1.0
        expected = shape_displacements(open_hand.joints[joint][None], g, digits)[0]      # (3,10)
        regressed = np.einsum("v,vcs->cs", open_hand.j_regressor[joint], open_hand.shapedirs)
        # the ring around the joint is weighted ~entirely to its digit
        ring = open_hand.j_regressor[joint] > 0
        assert groups[ring].argmax(1).tolist().count(groups[ring].argmax(1)[0]) == ring.sum()
        np.testing.assert_allclose(regressed, expected, atol=2e-4)


def test_pose_prior_is_a_grasp_distribution(open_hand):
    comps = open_hand.hands_components
    assert comps.shape == (45, 45)
    np.testing.assert_allclose(comps @ comps.T, np.eye(45), atol=1e-9)
    var = open_hand.extra["hands_variance"]
    assert (np.diff(var) <= 1e-6).all() and var.min() > 0  # ordered, full rank
    _, j = _pose(open_hand)
    axes = hand_axes(j)
    mean = open_hand.hands_mean.reshape(15, 3)
    mcp_flexion = [mean[k - 1] @ axes.flexion[k] for k in (1, 4, 7, 10)]
    assert all(np.deg2rad(15) < a < np.deg2rad(75) for a in mcp_flexion)  # the mean grasp is curled


def test_named_poses_curl_toward_the_palm(open_hand):
    _, rest = _pose(open_hand)
    axes = hand_axes(rest)
    _, fist = _pose(open_hand, hand_pose=named_pose(axes, "fist"))
    palm_centre = (rest[0] + rest[4]) / 2
    for tip in (17, 18, 19, 20):
        assert np.linalg.norm(fist[tip] - palm_centre) < 0.6 * np.linalg.norm(rest[tip] - palm_centre)
    _, pinch = _pose(open_hand, hand_pose=named_pose(axes, "pinch"))
    assert np.linalg.norm(pinch[16] - pinch[17]) < 0.4 * np.linalg.norm(rest[16] - rest[17])


def test_build_is_deterministic(open_hand, open_hand_path, tmp_path):
    again = write_hand_model(build_open_hand(), tmp_path / "again.pkl")
    assert again.read_bytes() == open_hand_path.read_bytes()
