"""The software renderer of the stills and videos (pipeline.hand.raster): the camera against
analytic projections, the filled pixels against an independent inside test at the pixel
centres, back faces and painter's order on scenes with a known answer."""

import numpy as np
import pytest

from pipeline.hand.raster import (AMBIENT, BACKGROUND, Camera, camera_basis, canvas, draw_mesh, finish,
                                  light_direction, shade_faces, view_direction)
from pipeline.hand.render import render_meshes
from pipeline.hand.video import PanelFigure

FRONT = (0.0, 0.0)  # elevation, azimuth: the camera on +z, right +x, up +y


def test_the_camera_basis_is_orthonormal_right_handed_with_y_up():
    np.testing.assert_allclose(camera_basis(*FRONT), np.eye(3), atol=1e-12)
    for view in [(30.0, -60.0), (-60.0, -120.0), (60.0, -60.0), (89.0, 10.0)]:
        b = camera_basis(*view)
        np.testing.assert_allclose(b @ b.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(b) == pytest.approx(1.0)
        np.testing.assert_allclose(b[2], view_direction(*view))
        assert b[0, 1] == pytest.approx(0.0, abs=1e-12) and b[1, 1] > 0  # right is level, up points up
    # from above (elevation 90) the camera is on +y
    np.testing.assert_allclose(view_direction(90.0, 0.0), [0.0, 1.0, 0.0], atol=1e-12)


def test_framing_centres_the_box_and_fits_its_corners():
    box = np.array([[0.1, -0.2, 0.0], [0.3, 0.2, 0.1]])
    for view in [FRONT, (30.0, -60.0), (-60.0, -120.0)]:
        cam = Camera.framing(box, view, 200, fill=0.8)
        corners = np.array([[x, y, z] for x in box[:, 0] for y in box[:, 1] for z in box[:, 2]])
        px, _ = cam.project(corners)
        assert np.abs(px - 100).max() == pytest.approx(80.0)  # the widest corner at fill of the half-panel
        np.testing.assert_allclose(cam.project(box.mean(0)[None])[0][0], [100.0, 100.0])
    # seen from the front the box is 0.2 x 0.4 m: 0.2 m of height spans 80 px, x right and y down
    cam = Camera.framing(box, FRONT, 200, fill=0.8)
    px, depth = cam.project(np.array([[0.3, 0.0, 0.05], [0.2, 0.2, 0.1]]))
    np.testing.assert_allclose(px, [[140.0, 100.0], [100.0, 20.0]])
    np.testing.assert_allclose(depth, [0.0, 0.05])


def _inside(px: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Signed distance (pixels) of points (N,2) inside a triangle (3,2), negative outside."""
    d = []
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        edge = b - a
        normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
        other = tri[(i + 2) % 3]
        sign = np.sign((other - a) @ normal)
        d.append(sign * ((px - a) @ normal))
    return np.min(d, axis=0)


def _front_scene():
    """A 100 px panel looking at the unit square of z = 0 from +z: 100 px a metre, pixel
    (x, y) = (100 x, 100 - 100 y)."""
    box = np.array([[0.0, 0.0, -0.5], [1.0, 1.0, 0.5]])
    return Camera.framing(box, FRONT, 100, fill=1.0)


def test_a_triangle_fills_the_pixels_inside_it_with_its_lambert_colour():
    cam = _front_scene()
    v = np.array([[0.1, 0.1, 0.0], [0.9, 0.3, 0.0], [0.4, 0.85, 0.0]])  # counter-clockwise seen from +z
    f = np.array([[0, 1, 2]])
    base = np.array([[0.8, 0.4, 0.2]])
    light = light_direction(*FRONT)
    image, draw = canvas(100, 100)
    draw_mesh(draw, cam, v, f, base, light)
    pixels = finish(image)
    expected = np.rint(base[0] * (AMBIENT + (1 - AMBIENT) * light[2]) * 255)
    np.testing.assert_allclose(shade_faces(v, f, light, base)[0] * 255, expected, atol=0.5)
    filled = np.all(pixels != BACKGROUND, axis=-1)
    np.testing.assert_array_equal(pixels[filled], np.broadcast_to(expected, (int(filled.sum()), 3)))
    # independent inside test at the pixel centres: all inside by more than a pixel are filled,
    # none outside by more than a pixel is
    ys, xs = np.mgrid[0:100, 0:100]
    centres = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1)
    tri_px, _ = cam.project(v)
    depth_in = _inside(centres, tri_px).reshape(100, 100)
    assert filled[depth_in > 1.0].all()
    assert not filled[depth_in < -1.0].any()
    (ax, ay), (bx, by) = tri_px[1] - tri_px[0], tri_px[2] - tri_px[0]
    area = 0.5 * abs(ax * by - ay * bx)
    assert filled.sum() == pytest.approx(area, rel=0.05)


def test_a_face_turned_away_from_the_camera_is_not_drawn():
    cam = _front_scene()
    v = np.array([[0.1, 0.1, 0.0], [0.9, 0.3, 0.0], [0.4, 0.85, 0.0]])
    image, draw = canvas(100, 100)
    draw_mesh(draw, cam, v, np.array([[0, 2, 1]]), np.array([[0.8, 0.4, 0.2]]), light_direction(*FRONT))
    assert np.all(finish(image) == BACKGROUND)


def _square(z: float) -> np.ndarray:
    return np.array([[0.2, 0.2, z], [0.8, 0.2, z], [0.8, 0.8, z], [0.2, 0.8, z]])


@pytest.mark.parametrize("near_first", [True, False])
def test_the_nearer_of_two_overlapping_faces_is_seen_whatever_their_order(near_first):
    cam = _front_scene()
    near, far = _square(0.2), _square(-0.2) + [0.3, 0.0, 0.0]
    quads = [near, far] if near_first else [far, near]
    colours = {id(near): [1.0, 0.0, 0.0], id(far): [0.0, 0.0, 1.0]}
    v = np.concatenate(quads)
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    c = np.array([colours[id(quads[0])]] * 2 + [colours[id(quads[1])]] * 2)
    image, draw = canvas(100, 100)
    draw_mesh(draw, cam, v, f, c, light_direction(*FRONT))
    pixels = finish(image)
    overlap = pixels[30:70, 55:75]          # x 0.55..0.75 m: both squares
    far_only = pixels[30:70, 85:95]         # x 0.85..0.95 m: the far square alone
    assert (overlap[..., 0] > 0).all() and (overlap[..., 2] == 0).all()
    assert (far_only[..., 2] > 0).all() and (far_only[..., 0] == 0).all()


def test_a_panel_figure_frame_has_encoder_friendly_size_and_its_panels_side_by_side():
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])
    box = np.array([[0.0, 0.0, -0.5], [1.0, 1.0, 0.5]])
    fig = PanelFigure(2, box, view=FRONT)
    red, blue = np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]])
    frame = fig.draw([("a", v, f, red), ("b", v, f, blue)], "caption")
    h, w, _ = frame.shape
    assert h % 16 == 0 and w % 16 == 0 and frame.dtype == np.uint8
    left, right = frame[:, : w // 2], frame[:, w // 2:]
    assert (left[..., 0] > 200).sum() > 0 and ((left[..., 2] > 200) & (left[..., 0] < 50)).sum() == 0
    assert ((right[..., 2] > 200) & (right[..., 0] < 50)).sum() > 1000
    with pytest.raises(ValueError, match="3 panels"):
        fig.draw([("a", v, f, red)] * 3)


def test_render_meshes_writes_a_png_with_a_panel_per_mesh_and_a_row_per_view(tmp_path):
    from PIL import Image

    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 1]])  # both sides, so every view sees it
    out = render_meshes([("one", v, f), ("two", v, f)], tmp_path / "m.png",
                        views=(FRONT, (0.0, 180.0)), points=[v, None])
    with Image.open(out) as im:
        width, height = im.size
        pixels = np.asarray(im.convert("RGB"))
    assert (width, height) == (2 * 352, 2 * 352)  # square panels
    assert not list(tmp_path.glob("*.tmp*"))
    # the markers of the first panel are drawn (matplotlib's tab:blue), none in the second
    blue = np.all(np.abs(pixels.astype(int) - (31, 119, 180)) < 20, axis=-1)
    assert blue[:, :352].sum() > 10 and blue[:, 352:].sum() == 0
