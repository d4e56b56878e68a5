"""The left/right mirror ``x -> -x`` of points and meshes.

A left hand and its object are handled as the right-hand scene mirrored by ``M = diag(-1, 1, 1)``:
points ``p -> M p`` (:data:`MIRROR`), meshes as :func:`mirrored_mesh`. Rotations and axis-angle
vectors mirror in :mod:`pipeline.geometry.rotations` (``mirror_matrix``, ``mirror_axis_angle``);
the hand model in :mod:`pipeline.hand.mirror`.
"""

from __future__ import annotations

import numpy as np
import trimesh

MIRROR = np.array([-1.0, 1.0, 1.0])  # multiply (...,3) points by it: x -> -x


def mirrored_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` mirrored by x -> -x in its own frame, the face winding flipped so that the
    normals still point out (how a left hand's object is seen in the right-hand world);
    vertex order kept."""
    return trimesh.Trimesh(np.asarray(mesh.vertices) * MIRROR, np.asarray(mesh.faces)[:, ::-1], process=False)
