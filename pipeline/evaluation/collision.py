"""Mesh-mesh collision on python-fcl: the broad phase of the intersection volume.

The object's BVH is built once (in its own frame); the hand's per frame, from only the
triangles that can reach the object's surface (:func:`surface_candidate_triangles`), which
keeps the per-frame build well under a millisecond. Metres throughout.
"""

from __future__ import annotations

import fcl
import numpy as np


def mesh_collision_object(vertices: np.ndarray, faces: np.ndarray) -> fcl.CollisionObject:
    """An fcl collision object (OBBRSS BVH, identity pose) of a triangle mesh.

    vertices (V,3) metres; faces (F,3) vertex ids (F may be a subset of a mesh's faces).
    """
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def meshes_collide(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    """True when the two meshes' triangles intersect (surfaces cross or touch).

    A mesh entirely inside the other has no crossing triangles: callers that need
    containment test one vertex of each against the other solid."""
    return fcl.collide(a, b, fcl.CollisionRequest(num_max_contacts=1), fcl.CollisionResult()) > 0


def surface_candidate_triangles(vertices: np.ndarray, faces: np.ndarray, distance_lower_bound: np.ndarray) -> np.ndarray:
    """Ids of the faces that may cross a surface, given a lower bound on each vertex's
    distance to that surface.

    vertices (V,3) metres; faces (F,3); distance_lower_bound (V,) metres, ``<= |d(v)|``.
    A triangle touching the surface at q has every vertex within its longest edge L of q,
    so a face with any vertex's bound above L cannot touch it: kept are the faces with
    ``max_i bound_i <= L``. Returns (K,) face ids.
    """
    tri = vertices[faces]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1).max(1)
    return np.flatnonzero(distance_lower_bound[faces].max(1) <= longest)
