"""The viewer's scene state without a browser: layouts, hand toggles, contact colours, frame text."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gears.viewer.app import frame_text
from gears.viewer.scene import OVERLAID, SIDE_BY_SIDE, panel_offsets
from model.clips import CONTACT_BOTH, CONTACT_NONE, CONTACT_PREDICTED, CONTACT_TRUE, TRUTH, Clip, clip_contacts, face_classes


def test_a_face_takes_the_strongest_class_of_its_vertices():
    classes = np.array([[CONTACT_NONE, CONTACT_PREDICTED, CONTACT_TRUE, CONTACT_BOTH]], np.uint8)
    faces = np.array([[0, 0, 0], [0, 1, 0], [1, 2, 0], [3, 0, 1]])
    assert face_classes(classes, faces).tolist() == [[CONTACT_NONE, CONTACT_PREDICTED, CONTACT_TRUE, CONTACT_BOTH]]


def test_panels_are_centred_a_step_apart():
    np.testing.assert_allclose(panel_offsets(3, 0.5), [-0.5, 0.0, 0.5])
    np.testing.assert_allclose(panel_offsets(1, 0.5), [0.0])


def _clip() -> Clip:
    """A 4 cm box at rest, the truth's cube touching it at frames 1-2, a 'fit' cube at frame 2 only."""
    obj = trimesh.creation.box((0.04, 0.04, 0.04)).subdivide()
    cube = trimesh.creation.box((0.01, 0.01, 0.01))
    far, touching = [0.0, -0.1, 0.0], [0.0, -0.022, 0.0]
    truth = np.stack([np.asarray(cube.vertices) + p for p in (far, touching, touching, far)])
    fit = np.stack([np.asarray(cube.vertices) + p for p in (far, far, touching, far)])
    t = 4
    return Clip("box", 30.0, np.asarray(obj.vertices), np.asarray(obj.faces), np.tile(np.eye(3), (t, 1, 1)),
                np.zeros((t, 3)), np.asarray(cube.faces), {TRUTH: truth, "fit": fit},
                {TRUTH: np.zeros((t, 21, 3)), "fit": np.zeros((t, 21, 3))})


@pytest.fixture
def viewer():
    import viser

    from gears.viewer.app import build_viewer
    from gears.viewer.sources import ClipCatalog

    clip = _clip()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    v = build_viewer(server, ClipCatalog("test", {"box": {"take": "k"}}, lambda _key: clip))
    yield v
    v.close()
    server.stop()


def test_side_by_side_and_overlaid_layouts(viewer):
    scene = viewer.scene
    assert scene.layout == SIDE_BY_SIDE and tuple(scene.panels) == (TRUTH, "fit")
    xs = [p.frame.position[0] for p in scene.panels.values()]
    assert xs[0] < 0 < xs[1] and xs[1] - xs[0] == pytest.approx(scene.frames.step)
    assert all(part.visible for p in scene.panels.values() for part in p.object_parts)

    viewer.layout_menu.value = OVERLAID
    viewer.colour_menu.value = "fit"
    assert [tuple(p.frame.position) for p in scene.panels.values()] == [(0, 0, 0)] * 2
    assert [p.object_parts[0].visible for p in scene.panels.values()] == [False, True]   # one object: the fit's
    assert scene.panels[TRUTH].hand.color != scene.panels["fit"].hand.color             # distinct tints

    viewer.layout_menu.value = SIDE_BY_SIDE
    viewer.checkboxes[TRUTH].value = False
    assert not scene.panels[TRUTH].hand.visible and not scene.panels[TRUTH].object_parts[0].visible
    assert scene.panels["fit"].frame.position[0] == 0.0     # the one visible panel, centred


def test_frames_recolour_the_object_and_report_the_metrics(viewer):
    scene = viewer.scene
    contacts = clip_contacts(scene.clip)
    viewer.set_frame(1)           # the truth touches, the fit does not
    assert scene.panels["fit"].object_parts[CONTACT_TRUE].faces.shape[0] > 1
    assert scene.panels["fit"].object_parts[CONTACT_BOTH].faces.shape[0] == 1      # the empty placeholder
    viewer.slider.value = 3       # 1-based: frame 2, both touch
    assert viewer.frame == 2
    assert scene.panels["fit"].object_parts[CONTACT_BOTH].faces.shape[0] > 1
    np.testing.assert_array_equal(scene.panels["fit"].hand.vertices, scene.clip.hands["fit"][2].astype(np.float32))
    text = viewer.text.content
    assert text == frame_text(scene.clip, contacts, 2, {TRUTH, "fit"}, SIDE_BY_SIDE)
    assert "**frame 3 / 4**" in text and f"fit: PD {contacts['fit'].pd_mm[2]:.1f} mm, C-IoU" in text
    assert f"C-IoU {contacts['fit'].ciou_pct[2]:.0f} %" in text and contacts["fit"].ciou_pct[2] > 0


def test_play_advances_at_the_chosen_speed_and_pause_stops(viewer):
    import time

    seen = []
    viewer.slider.on_update(lambda _: seen.append(viewer.frame))
    viewer.speed_menu.value = "2x"                  # 60 frames/s
    viewer.toggle_play()
    time.sleep(1.0)
    viewer.toggle_play()
    played = len(seen)
    time.sleep(0.2)
    assert 30 <= played <= 70 and len(seen) == played        # a loaded machine may lag, never run ahead
    assert set(seen) == {0, 1, 2, 3}                         # loops over the 4 frames
    assert viewer.play_button.label == "Play"
