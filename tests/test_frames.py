"""Canonicalized frames: resampling, mirroring, joints, segments and the trajectory feature."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from pipeline.data.frames import (FrameParams, canonical_segments, hand_joints, interaction_segments, mirror_record,
                                  resample_record)
from pipeline.data.grab import LEFT_HAND_IDS, RIGHT_HAND_IDS
from pipeline.data.records import DataFormatError, SequenceRecord
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.trajectory_feature import TRAJ_OFFSETS, trajectory_features
from pipeline.hand.layer import model_with_template


def _record(t=240, fps=120.0, side="right", seed=0, template=None, contact=None):
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, t)
    obj_rot = Rotation.from_rotvec(np.outer(s, [0, 0, 0.8])).as_matrix()
    return SequenceRecord(
        name=f"s1/box_lift_{seed}", source="grab", side=side, fps=fps,
        global_orient=np.outer(s, [0.3, -0.2, 0.5]) + np.array([1.2, 0.1, -0.3]),
        hand_pose=rng.normal(scale=0.2, size=(1, 45)) * s[:, None],
        transl=np.outer(1 - s, [0.25, 0.0, 0.05]) + np.array([-0.05, 0.0, 0.76]),
        betas=None, hand_template=template, object_name="box", object_mesh=Path("box.ply"),
        object_rotation=obj_rot, object_translation=np.outer(s, [0, 0, 0.1]) + np.array([0, 0, 0.8]),
        contact=contact)


def test_resampling_120_to_30_takes_every_fourth_frame():
    rec = _record()
    out = resample_record(rec, 30.0)
    assert out.num_frames == 60 and out.fps == 30.0
    np.testing.assert_allclose(out.transl, rec.transl[::4], atol=1e-12)
    np.testing.assert_allclose(out.object_rotation, rec.object_rotation[::4], atol=1e-12)
    np.testing.assert_allclose(Rotation.from_rotvec(out.global_orient).as_matrix(),
                               Rotation.from_rotvec(rec.global_orient[::4]).as_matrix(), atol=1e-12)


def test_resampling_at_an_uneven_ratio_interpolates_translation_and_rotation():
    t = 101
    rec = _record(t=t, fps=100.0)
    # constant angular velocity about z and constant velocity: SLERP and lerp are exact
    rec.object_rotation = Rotation.from_rotvec(np.outer(np.arange(t) / 100, [0, 0, 1.5])).as_matrix()
    rec.object_translation = np.outer(np.arange(t) / 100, [0.2, -0.1, 0.05])
    out = resample_record(rec, 30.0)
    times = np.arange(out.num_frames) / 30.0
    assert out.num_frames == 31
    np.testing.assert_allclose(out.object_translation, np.outer(times, [0.2, -0.1, 0.05]), atol=1e-12)
    np.testing.assert_allclose(out.object_rotation, Rotation.from_rotvec(np.outer(times, [0, 0, 1.5])).as_matrix(),
                               atol=1e-9)


def test_a_mirrored_left_hand_has_the_mirrored_joints(open_hand):
    template = open_hand.v_template * np.array([-1.0, 1.0, 1.0]) * 1.05   # a left subject's template
    left = _record(t=20, side="left", template=template)
    model = model_with_template(open_hand, template, side="left", dtype=torch.float64)
    with torch.no_grad():
        direct = model(torch.as_tensor(left.global_orient), torch.as_tensor(left.hand_pose), None,
                       torch.as_tensor(left.transl)).joints.numpy()
    right = mirror_record(left)
    assert right.side == "right"
    np.testing.assert_allclose(hand_joints(open_hand, right), direct * np.array([-1.0, 1.0, 1.0]), atol=1e-12)
    # the object moves with the mirrored world: M (R v + t) = (M R M)(M v) + M t
    v = np.array([0.01, 0.02, -0.03])
    m = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(right.object_rotation[5] @ (v * m) + right.object_translation[5],
                               (left.object_rotation[5] @ v + left.object_translation[5]) * m, atol=1e-12)


def test_trajectory_feature_on_a_straight_line():
    t = 50
    rot0 = Rotation.from_rotvec([0.3, -0.4, 1.1]).as_matrix()
    vel = np.array([0.01, -0.002, 0.004])
    wrist = np.outer(np.arange(t), vel) + np.array([0.1, 0.2, 0.3])
    nearest = np.tile([0.5, 0.0, 0.0], (t, 1))
    feat = trajectory_features(wrist, np.tile(rot0, (t, 1, 1)), nearest).reshape(t, 21, 12)
    assert feat.shape == (t, 21, 12) and len(TRAJ_OFFSETS) == 21
    i = 20
    for m, o in enumerate(TRAJ_OFFSETS):
        j = int(np.clip(i + o, 0, t - 1))
        np.testing.assert_allclose(feat[i, m, 0:3], rot0.T @ (nearest[j] - wrist[j]), atol=1e-6)
        np.testing.assert_allclose(feat[i, m, 3:6], rot0.T @ (vel * (j - i)), atol=1e-6)
        np.testing.assert_allclose(feat[i, m, 6:12], [1, 0, 0, 0, 1, 0], atol=1e-6)
    # clamped at the start: the 10 past entries of frame 0 all repeat frame 0
    np.testing.assert_allclose(feat[0, :10, 3:6], 0.0, atol=1e-7)


def test_segments_follow_the_published_rules():
    near = np.ones(100, bool)
    near[40:45] = False                                  # wrist far for 5 frames
    other = np.zeros(100, bool)
    other[80:] = True                                    # the other hand grabs the object
    own = np.zeros(100, bool)
    own[10] = True
    assert interaction_segments(near, other, own, 30, require_contact=False) == [(0, 40), (45, 80)]
    assert interaction_segments(near, other, own, 30, require_contact=True) == [(0, 40)]
    assert interaction_segments(near, other, None, 36, require_contact=True) == [(0, 40)]


def test_canonical_segments_of_a_record(open_hand):
    t = 240
    contact = np.zeros((t, 8), np.int16)
    contact[100:, 0] = RIGHT_HAND_IDS[3]
    contact[200:, 1] = LEFT_HAND_IDS[0]                  # the left hand touches from frame 200 on
    rec = _record(t=t, contact=contact)
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    segs = canonical_segments(rec, open_hand, ObjectField(box), FrameParams())
    assert len(segs) == 1
    seg = segs[0]
    assert seg.start == 0 and seg.num_frames == 50       # 120 fps -> 30; frames 0..49 before the left hand
    assert seg.split == "train" and not seg.mirrored
    np.testing.assert_allclose(seg.joints_local[:, 0], 0.0, atol=1e-12)
    joints = hand_joints(open_hand, resample_record(rec, 30.0))[:50]
    np.testing.assert_allclose(np.linalg.norm(seg.joints_local - seg.joints_local[:, :1], axis=-1),
                               np.linalg.norm(joints - joints[:, :1], axis=-1), atol=1e-12)
    np.testing.assert_allclose(seg.wrist_pos, joints[:, 0], atol=1e-12)
    assert seg.traj.shape == (50, 252) and np.isfinite(seg.traj).all()


def test_far_object_gives_no_segment(open_hand):
    rec = _record(t=120)
    rec.object_translation = rec.object_translation + np.array([5.0, 0, 0])
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    assert canonical_segments(rec, open_hand, ObjectField(box), FrameParams()) == []


def test_bad_records_are_refused(open_hand):
    rec = _record(t=40)
    rec.hand_pose[3, 5] = np.nan
    with pytest.raises(DataFormatError, match="NaN"):
        rec.validate("seq.npz")
    empty = _record(t=40)
    for key in ("global_orient", "hand_pose", "transl", "object_rotation", "object_translation"):
        setattr(empty, key, getattr(empty, key)[:0])
    with pytest.raises(DataFormatError, match="no frames"):
        empty.validate("seq.npz")
    with pytest.raises(DataFormatError, match="frame rate"):
        resample_record(_record(t=40, fps=0.0), 30.0)
    with pytest.raises(ValueError, match="no faces"):
        ObjectField(trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), int)))
