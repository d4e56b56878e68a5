"""Tip pinches from above on thin and small objects lying on a table, checked with
trimesh (an independent distance and inside test), and the field's sign on meshes flagged
non-watertight against trimesh's inside test."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from pipeline.data.synth.grasps import DIGITS, GraspSettings, GraspSynthesizer, pinch_pair, pinch_share
from pipeline.geometry.object_field import ObjectField
from pipeline.hand.layer import HandModel

TABLE = 0.0  # table top (object-frame z) of the boxes below


def _on_table(extents) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    box.apply_translation((0.0, 0.0, TABLE + extents[2] / 2))
    return box


@pytest.fixture(scope="module")
def synth(open_hand):
    return GraspSynthesizer(HandModel(open_hand, dtype=torch.float32), np.zeros(10), GraspSettings(attempts=40))


@pytest.mark.parametrize("extents", [(0.12, 0.03, 0.012), (0.04, 0.04, 0.04)], ids=["thin_flat_box", "small_cube"])
def test_pinch_from_above_meets_the_acceptance_rule(synth, extents):
    mesh = _on_table(extents)
    points, faces = trimesh.sample.sample_surface_even(mesh, 6000, seed=0)
    normals = mesh.face_normals[faces]
    assert pinch_share(points, TABLE) == 0.8
    field = ObjectField(mesh, grid_pitch=0.003)
    rng = np.random.default_rng(0)
    grasp = None
    for _ in range(3):
        grasp = synth.synthesize(field, points, normals, rng, floor_z=TABLE)
        if grasp is not None:
            break
    assert grasp is not None
    verts = grasp["vertices"]
    # the returned vertices are the hand posed by the returned parameters
    again, _ = synth._forward(grasp["global_orient"][None], grasp["hand_pose"][None], grasp["transl"][None])
    np.testing.assert_allclose(verts, again[0], atol=1e-6)
    _, dist, _ = trimesh.proximity.closest_point(mesh, verts)
    inside = mesh.contains(verts)
    signed = np.where(inside, -dist, dist)
    touching = [d for d in DIGITS if dist[synth.digit_vertices[d]].min() <= 0.003]
    assert "thumb" in touching and len(touching) >= 3, touching
    assert signed.min() >= -0.002
    assert verts[:, 2].min() >= TABLE                       # nothing under the table top
    # thumb and fingers on opposite sides of the box
    centre = mesh.bounds.mean(0)
    thumb_tip, finger_tips = grasp["joints"][16], grasp["joints"][17:19]
    axis = finger_tips.mean(0) - thumb_tip
    assert (thumb_tip - centre) @ axis < 0 < ((finger_tips - centre) @ axis).min()


def test_pinch_pair_spans_the_box_width():
    mesh = _on_table((0.1, 0.024, 0.015))
    points, faces = trimesh.sample.sample_surface_even(mesh, 8000, seed=1)
    normals = mesh.face_normals[faces]
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(20):
        pair = pinch_pair(points, normals, rng, TABLE)
        if pair is None:
            continue
        a, b = pair
        found += 1
        assert TABLE + 0.003 <= a[2]
        if abs(a[1]) > 0.0119:  # a on a long side: b on the other one, the width apart
            assert abs(b[1] + a[1]) < 1e-3 and abs(abs(b[1] - a[1]) - 0.024) < 1e-3
            assert np.linalg.norm((b - a)[[0, 2]]) < 0.004
    assert found >= 10
    # nothing to pinch on a box wider than the hand's span in both directions
    wide = _on_table((0.2, 0.2, 0.02))
    points, faces = trimesh.sample.sample_surface_even(wide, 8000, seed=1)
    assert all(pinch_pair(points, wide.face_normals[faces], rng, TABLE) is None for _ in range(10))


def test_non_watertight_sign_matches_the_inside_test_near_sharp_edges():
    # a thin wedge (10 deg apex): off its sharp edge the closest triangle's own normal can face
    # away from the point; the sign must still say outside
    half = np.tan(np.deg2rad(5.0)) * 0.08
    section = np.array([[0.0, 0.0], [0.08, -half], [0.08, half]])
    wedge = trimesh.creation.extrude_polygon(trimesh.path.polygons.Polygon(section), 0.05)
    assert wedge.is_watertight
    field = ObjectField(wedge, watertight=False)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.02, 0.1, 20000), rng.uniform(-0.03, 0.03, 20000), rng.uniform(0.005, 0.045, 20000)]
    _, dist, _ = trimesh.proximity.closest_point(wedge, pts)
    keep = dist > 0.0005
    d = field.signed_distance(pts[keep])
    np.testing.assert_array_equal(d < 0, wedge.contains(pts[keep]))
    np.testing.assert_allclose(np.abs(d), dist[keep], atol=1e-5)


def test_pinch_free_curl_leaves_ring_and_pinky_curled_and_changes_nothing_else(open_hand):
    """The same draws place the same pinch; only the ring's and pinky's closing target changes:
    index, middle and thumb end where they did, ring and pinky at most as curled, on a small cube."""
    from pipeline.hand.kinematic_tree import FINGER_CHAINS

    mesh = _on_table((0.04, 0.04, 0.04))
    points, faces = trimesh.sample.sample_surface_even(mesh, 6000, seed=0)
    normals = mesh.face_normals[faces]
    field = ObjectField(mesh, grid_pitch=0.003)
    model = HandModel(open_hand, dtype=torch.float32)
    grasps = {}
    for curl in (None, (0.3, 0.3)):
        synth = GraspSynthesizer(model, np.zeros(10), GraspSettings(attempts=40, pinch_free_curl=curl))
        grasps[curl] = synth.synthesize(field, points, normals, np.random.default_rng(2), grasp_type="pinch",
                                        floor_z=TABLE)
    before, after = grasps[None], grasps[(0.3, 0.3)]
    assert before is not None and after is not None
    np.testing.assert_array_equal(before["transl"], after["transl"])

    def flexion(grasp, finger):
        pose = grasp["hand_pose"].reshape(15, 3)
        return np.linalg.norm(pose[[j - 1 for j in FINGER_CHAINS[finger][:3]]], axis=1)

    for finger in ("thumb", "index", "middle"):
        np.testing.assert_allclose(flexion(after, finger), flexion(before, finger), atol=1e-9)
    loose = sum(flexion(after, f).sum() for f in ("ring", "pinky"))
    assert loose < sum(flexion(before, f).sum() for f in ("ring", "pinky")) - 0.3
    # each ring / pinky joint ends between its open pre-shape and 0.3 of its flexion limit (its
    # rotation angle holds the MCP's few-degree spread too: 0.02 rad of slack)
    limits = np.deg2rad([90.0, 110.0, 80.0])
    for finger in ("ring", "pinky"):
        start = np.linalg.norm(after["open_pose"].reshape(15, 3)[[j - 1 for j in FINGER_CHAINS[finger][:3]]], axis=1)
        assert (flexion(after, finger) <= np.maximum(start, 0.3 * limits) + 0.02).all()
    for bad in ((0.5, 0.2), (-0.1, 0.5), (0.2, 1.2), (0.3,)):
        with pytest.raises(ValueError, match="pinch_free_curl"):
            GraspSettings(pinch_free_curl=bad)
