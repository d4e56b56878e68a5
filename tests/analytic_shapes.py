"""Known shapes for the baselines' feature tests: a rotation about z and an evenly spread
sample of a sphere, whose distances have closed forms."""

from __future__ import annotations

import numpy as np

from pipeline.geometry.sensors import ObjectPoints


def rot_z(angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad) about z, (3,3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def sphere_points(centre: np.ndarray, radius: float, n: int) -> ObjectPoints:
    """A Fibonacci sample of the sphere (centre (3,), radius m) with its outward normals."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    normals = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], 1)
    return ObjectPoints(np.asarray(centre) + radius * normals, normals)
