"""`gears view` in a real browser: headless Chromium (software WebGL) draws the viewer's scene,
and moving the frame slider moves the hand and recolours the object where it touches.

Needs Debian's chromium and chromium-driver (`make test` installs them); skipped, with the
reason, only when they are absent.
"""

from __future__ import annotations

import io
import shutil
import socket
import time
from types import SimpleNamespace

import imageio.v3 as iio
import numpy as np
import pytest
import trimesh

from pipeline.geometry.rotations import axis_angle_to_matrix

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(CHROMIUM is None or CHROMEDRIVER is None,
                                reason="needs Debian's chromium and chromium-driver (make test installs them)")

WIDTH, HEIGHT = 1200, 800
# the finger's centre per frame: left of the box, on its front-left edge (touching), right of it
FINGER_X = (-0.10, -0.06, -0.03, 0.06, 0.10)
CONTACT_FRAME = 2


def _prediction_dir(out):
    """A gears predict output: a 6 cm box (subdivided once) at rest and a 1 cm 'finger' cube
    passing in front of it along x, touching the box's front-left edge at CONTACT_FRAME."""
    from model.predict_io import write_prediction
    from model.trajectory import Trajectory

    obj = trimesh.creation.box((0.06, 0.06, 0.06)).subdivide()
    finger = trimesh.creation.box((0.01, 0.01, 0.01))
    t = len(FINGER_X)
    verts = np.stack([np.asarray(finger.vertices) + [x, -0.03, 0.0] for x in FINGER_X])
    zeros = np.zeros((t, 3))
    pred = SimpleNamespace(vertices=verts, faces=np.asarray(finger.faces), joints=np.zeros((t, 21, 3)),
                           global_orient=zeros, hand_pose=np.zeros((t, 45)), betas=np.zeros(10), transl=zeros,
                           network_joints=np.zeros((t, 21, 3)), init_joints=np.zeros((t, 21, 3)), fps=30.0)
    traj = Trajectory(zeros, zeros, zeros, axis_angle_to_matrix(zeros), 30.0)
    write_prediction(pred, out, traj, obj, "box", meshes=False)
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _hsv(img: np.ndarray) -> np.ndarray:
    """(H,W,3) uint8 RGB -> (H,W,3) hue in degrees, saturation and value in [0, 1]."""
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(img.astype(np.float64) / 255.0)
    hsv[..., 0] *= 360.0
    return hsv


def _masks(img: np.ndarray) -> dict[str, np.ndarray]:
    """Pixels of each drawn colour, by hue and saturation (shading changes the brightness and,
    where the light is strong, washes the colour out; those pixels count as none):
    skin (the hand, hue ~22, saturation ~0.33), blue-grey (the object, no contact, hue ~216)
    and orange (the object, contact, hue ~32, saturation ~0.9)."""
    hsv = _hsv(img)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    lit = v > 0.25
    return {"skin": lit & (h > 5) & (h < 40) & (s > 0.12) & (s < 0.5),
            "object": lit & (h > 195) & (h < 235) & (s > 0.15),
            "contact": lit & (h > 20) & (h < 45) & (s > 0.65)}


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    import viser
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    from gears.viewer.app import build_viewer
    from gears.viewer.sources import prediction_catalog

    catalog = prediction_catalog(_prediction_dir(tmp_path_factory.mktemp("view") / "out"))
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    viewer = build_viewer(server, catalog)
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--use-gl=angle",
                 "--ignore-gpu-blocklist", "--no-sandbox", "--disable-dev-shm-usage",
                 f"--window-size={WIDTH},{HEIGHT}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        driver.get(f"http://127.0.0.1:{server.get_port()}")
        yield SimpleNamespace(viewer=viewer, driver=driver)
    finally:
        driver.quit()
        viewer.close()
        server.stop()


def _scene_pixels(driver) -> np.ndarray:
    """The screenshot's middle, where the scene is drawn (away from the GUI panel on the right
    and viser's notices in the top-left corner), RGB."""
    img = iio.imread(io.BytesIO(driver.get_screenshot_as_png()))[..., :3]
    h, w = img.shape[:2]
    return img[int(0.2 * h):int(0.95 * h), int(0.25 * w):int(0.7 * w)]


def _wait_for(driver, condition, what: str, timeout: float = 60.0):
    """The scene pixels once ``condition(masks)`` holds (polled), else fail naming ``what``."""
    end = time.monotonic() + timeout
    while True:
        img = _scene_pixels(driver)
        masks = _masks(img)
        if condition(masks):
            return img, masks
        if time.monotonic() > end:
            counts = {k: int(m.sum()) for k, m in masks.items()}
            pytest.fail(f"the browser did not draw {what} within {timeout:.0f} s (pixels: {counts})")
        time.sleep(0.5)


def _centre_x(mask: np.ndarray) -> float:
    return float(np.nonzero(mask)[1].mean())


def test_the_browser_draws_the_hand_and_the_object_and_follows_the_frame_slider(browser):
    viewer, driver = browser.viewer, browser.driver
    assert viewer.frame == 0 and len(viewer.scene.panels) == 1

    # frame 0: the finger left of the box, no contact
    img0, m0 = _wait_for(driver, lambda m: m["skin"].sum() > 150 and m["object"].sum() > 3000,
                         "the hand and the object")
    assert m0["contact"].sum() < 20                       # nothing touches yet
    assert _centre_x(m0["skin"]) < _centre_x(m0["object"]) - 100    # the hand is left of the object

    # the slider (the GUI handle the page's slider syncs with) to the touching frame
    viewer.slider.value = CONTACT_FRAME + 1
    assert viewer.frame == CONTACT_FRAME
    classes = viewer.scene.frames.face_class["prediction"][CONTACT_FRAME]
    assert (classes == 1).sum() > 0                       # predicted-contact faces to draw orange
    img2, m2 = _wait_for(driver, lambda m: m["contact"].sum() > 150, "the contact colour")
    assert abs(_centre_x(m2["skin"]) - _centre_x(m2["object"])) < abs(_centre_x(m0["skin"]) - _centre_x(m0["object"]))
    assert not np.array_equal(img0, img2)

    # and the panel text in the page says so
    assert f"frame {CONTACT_FRAME + 1} / {len(FINGER_X)}" in driver.find_element("tag name", "body").text

    # the last frame: right of the box, no contact again
    viewer.set_frame(len(FINGER_X) - 1)
    img4, m4 = _wait_for(driver, lambda m: m["contact"].sum() < 20 and m["skin"].sum() > 150
                         and _centre_x(m["skin"]) > _centre_x(m["object"]) + 100, "the hand right of the object")
    assert viewer.slider.value == len(FINGER_X)
