"""Clips (model/clips.py): per-frame contacts, PD, C-IoU and contact classes on an analytic
scene, and the MP4 a clip encodes to, read back with the decoder."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest
import trimesh
from matplotlib.colors import rgb_to_hsv

from model.clips import (CONTACT_BOTH, CONTACT_NONE, CONTACT_PREDICTED, CONTACT_TRUE, TRUTH, Clip, clip_contacts,
                         clip_video, contact_classes)


def _object() -> trimesh.Trimesh:
    """A 10 cm cube whose faces are regular 9 x 9 vertex grids (spacing 12.5 mm)."""
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    for _ in range(3):
        box = box.subdivide()
    return box


def _slab(axis: int) -> trimesh.Trimesh:
    """A "hand": a 4 x 4 cm bar from 5 mm inside the cube's +axis face to 15 cm out."""
    extents = np.full(3, 0.04)
    extents[axis] = 0.155
    centre = np.zeros(3)
    centre[axis] = 0.045 + 0.155 / 2
    return trimesh.creation.box(extents, trimesh.transformations.translation_matrix(centre))


def _clip(frames: int = 3) -> Clip:
    obj = _object()
    pred, truth = _slab(0), _slab(1)
    # the object moves and turns; the hands move with it (same relative pose every frame)
    angles = np.linspace(0, 0.5, frames)
    rot = np.stack([trimesh.transformations.rotation_matrix(a, [0, 0, 1])[:3, :3] for a in angles])
    transl = np.stack([[0.01 * t, 0.02, 0.0] for t in range(frames)])
    world = lambda v: np.einsum("tij,nj->tni", rot, v) + transl[:, None]  # noqa: E731
    assert len(pred.vertices) == len(truth.vertices) and np.array_equal(pred.faces, truth.faces)
    return Clip("cube", 30.0, np.asarray(obj.vertices), np.asarray(obj.faces), rot, transl, np.asarray(pred.faces),
                {TRUTH: world(truth.vertices), "full": world(pred.vertices)},
                {TRUTH: np.zeros((frames, 21, 3)), "full": np.zeros((frames, 21, 3))})


def _expected_contacts(vertices: np.ndarray, axis: int) -> np.ndarray:
    """Object vertices inside the bar or within 2 mm of it: on the +axis face, |other| <= 20 mm
    (the grid's nearest points beyond are 25 mm out, 5 mm from the bar)."""
    others = [a for a in range(3) if a != axis]
    return np.isclose(vertices[:, axis], 0.05) & (np.abs(vertices[:, others]) <= 0.0201).all(1)


def test_contacts_pd_and_ciou_of_an_analytic_scene():
    clip = _clip()
    got = clip_contacts(clip)
    assert list(got) == [TRUTH, "full"]
    pred_map, true_map = (_expected_contacts(clip.object_vertices, a) for a in (0, 1))
    assert pred_map.sum() == 9 and true_map.sum() == 9 and not (pred_map & true_map).any()
    for t in range(clip.num_frames):
        np.testing.assert_array_equal(got["full"].contacts[t], pred_map)
        np.testing.assert_array_equal(got[TRUTH].contacts[t], true_map)
    # the bars' inner corners are 5 mm deep in the cube
    np.testing.assert_allclose(got["full"].pd_mm, 5.0, atol=1e-6)
    np.testing.assert_allclose(got[TRUTH].pd_mm, 5.0, atol=1e-6)
    # disjoint maps: IoU 0 in every frame; the truth against itself: 100
    np.testing.assert_allclose(got["full"].ciou_pct, 0.0)
    np.testing.assert_allclose(got[TRUTH].ciou_pct, 100.0)
    cls = got["full"].classes[0]
    assert set(np.flatnonzero(cls == CONTACT_PREDICTED)) == set(np.flatnonzero(pred_map))
    assert set(np.flatnonzero(cls == CONTACT_TRUE)) == set(np.flatnonzero(true_map))
    assert (cls[~(pred_map | true_map)] == CONTACT_NONE).all()
    # the truth's own colouring: where it touches, "true"; nothing "predicted"
    assert set(np.unique(got[TRUTH].classes)) == {CONTACT_NONE, CONTACT_TRUE}


def test_contact_classes():
    p = np.array([True, True, False, False])
    t = np.array([True, False, True, False])
    assert contact_classes(p, t).tolist() == [CONTACT_BOTH, CONTACT_PREDICTED, CONTACT_TRUE, CONTACT_NONE]


def _hue_fraction(image: np.ndarray, lo: float, hi: float) -> float:
    hsv = rgb_to_hsv(image / 255.0)
    return float(((hsv[..., 0] * 360 >= lo) & (hsv[..., 0] * 360 <= hi) & (hsv[..., 1] > 0.25)
                  & (hsv[..., 2] > 0.2)).mean())


def test_the_clip_video_decodes_with_one_frame_per_frame_and_panels_that_show_hand_and_object(tmp_path):
    clip = _clip(frames=4)
    out = clip_video(clip, tmp_path / "clip.mp4")
    reader = imageio.get_reader(out)
    assert reader.count_frames() == 4
    assert reader.get_meta_data()["fps"] == pytest.approx(30.0)
    image = reader.get_data(2)
    reader.close()
    h, w, _ = image.shape
    assert w % 16 == 0 and h % 16 == 0
    halves = image[:, : w // 2], image[:, w // 2:]
    for half in halves:
        assert _hue_fraction(half, 10, 40) > 0.002            # skin (the bars)
        assert _hue_fraction(half, 200, 235) > 0.002          # the object, no contact: blue-grey
    # both panels show the true contact in green (the prediction misses it: true only)
    assert _hue_fraction(halves[0], 110, 160) > 0.0002
    assert _hue_fraction(halves[1], 110, 160) > 0.0002
    # every second frame, at half the rate: the same real-time length
    reader = imageio.get_reader(clip_video(clip, tmp_path / "half.mp4", stride=2))
    assert reader.count_frames() == 2 and reader.get_meta_data()["fps"] == pytest.approx(15.0)
    reader.close()
