"""Closing the holes of a hand mesh (MANO is open at the wrist) so inside tests are defined."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Directed half-edges (E,2) of ``faces`` (F,3) that have no opposite half-edge.

    On a consistently wound mesh these are the edges of its holes, each oriented as the
    face that holds it traverses it.
    """
    faces = np.asarray(faces, dtype=np.int64)
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    n = int(faces.max()) + 1 if faces.size else 0
    key = half[:, 0] * n + half[:, 1]
    opposite = half[:, 1] * n + half[:, 0]
    return half[~np.isin(opposite, key)]


def seal_hand(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Close every boundary loop of a mesh with a fan of triangles around the loop's centroid.

    vertices (..., V, 3) metres (any leading frame dimensions; the same topology for all);
    faces (F, 3) consistently wound. Returns (vertices (..., V + L, 3), faces (F + B, 3)):
    L loops get one centroid vertex each (appended after the original vertices, so vertex
    ids 0..V-1 keep their meaning); each boundary half-edge (a, b) gets the face
    (b, a, centroid), wound like the rest of the mesh. A closed mesh comes back unchanged.
    """
    vertices = np.asarray(vertices)
    faces = np.asarray(faces, dtype=np.int64)
    edges = boundary_edges(faces)
    if len(edges) == 0:
        return vertices, faces
    n_vertices = vertices.shape[-2]
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    _, label = connected_components(graph, directed=False)
    loop_vertices = np.unique(edges.ravel())
    loops, loop_of = np.unique(label[loop_vertices], return_inverse=True)
    centroids = []
    for k in range(len(loops)):
        members = loop_vertices[loop_of == k]
        centroids.append(vertices[..., members, :].mean(-2))
    new_vertices = np.concatenate([vertices, np.stack(centroids, -2)], -2)
    centre_id = n_vertices + np.searchsorted(loops, label[edges[:, 0]])
    caps = np.stack([edges[:, 1], edges[:, 0], centre_id], 1)
    return new_vertices, np.concatenate([faces, caps])
