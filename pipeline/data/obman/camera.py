"""The camera of our synthetic ObMan files: a random Blender camera looking at the grasp and
ObMan's pinhole intrinsics (the render fields ``cam_extr``, ``cam_calib``, ``coords_2d``)."""

from __future__ import annotations

import numpy as np

FOCAL_PX = 480.0
IMAGE_SIZE = 256


def camera_intrinsics(focal_px: float = FOCAL_PX, image_size: int = IMAGE_SIZE) -> np.ndarray:
    """(3,3) pinhole intrinsics for OpenCV-frame points, principal point at the image centre."""
    c = image_size / 2.0
    return np.array([[focal_px, 0.0, c], [0.0, focal_px, c], [0.0, 0.0, 1.0]])


def look_at_camera(rng: np.random.Generator, target: np.ndarray | None = None,
                   distance_range: tuple[float, float] = (0.4, 0.6),
                   max_roll_deg: float = 10.0) -> np.ndarray:
    """A random Blender camera looking at ``target`` (3,) (default the origin).

    The camera sits at a uniformly random direction, ``distance_range`` metres from the
    target, its -z axis through the target, y roughly along world +z, then rolled about its
    optical axis by a uniform angle in +-``max_roll_deg``. Returns (4,4) world -> Blender
    camera (so the target lands on the camera's -z axis).
    """
    target = np.zeros(3) if target is None else np.asarray(target, dtype=np.float64)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    distance = rng.uniform(*distance_range)
    centre = target + distance * direction
    forward = -direction                                   # camera -z, in world coordinates
    up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ up) > 0.95:                            # looking straight up or down
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    cam_to_world = np.stack([right, cam_up, -forward], axis=1)   # columns: camera x, y, z
    roll = np.deg2rad(rng.uniform(-max_roll_deg, max_roll_deg))
    c, s = np.cos(roll), np.sin(roll)
    roll_z = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rotation = roll_z @ cam_to_world.T
    extr = np.eye(4)
    extr[:3, :3] = rotation
    extr[:3, 3] = -rotation @ centre
    return extr
