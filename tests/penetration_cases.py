"""A box cutting a known depth into a hand sequence, and the deepest hand vertex inside it."""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.rotations import axis_angle_to_matrix


def cutting_box(vertices, depth: float, seed: int = 0, offset=(0.0, 0.0, 0.0)):
    """A 20 cm box whose top face cuts ``depth`` (m) into each frame's hand (vertices
    (T,V,3), tensor or array) from a random fixed direction: (mesh, rotations (T,3,3),
    translations (T,3)), world point = R_t p + t_t. ``offset`` (m) moves the box off its
    own frame's origin (the same box in the world), so that mirroring the mesh changes it."""
    rot = axis_angle_to_matrix(torch.randn(3, generator=torch.Generator().manual_seed(seed), dtype=torch.float64))
    normal = rot[:, 2]
    verts = torch.as_tensor(vertices).double()
    top = (verts @ normal).min(1).values + depth  # the face's height along the normal, per frame
    centre = verts.mean(1)
    transl = centre + (top - centre @ normal - 0.1)[:, None] * normal
    frames = len(verts)
    offset = torch.as_tensor(offset, dtype=torch.float64)
    mesh = trimesh.creation.box((0.2, 0.2, 0.2))
    mesh.apply_translation(offset.numpy())
    return mesh, rot.expand(frames, 3, 3).numpy(), (transl - rot @ offset).numpy()


def max_depth_mm(mesh, rotations, translations, vertices) -> float:
    """The deepest of the vertices (T,V,3) inside ``mesh`` posed by rotations, translations."""
    local = np.einsum("tvi,tij->tvj", np.asarray(vertices, np.float64) - translations[:, None], rotations)
    return float(-min(ObjectField(mesh).signed_distance(local).min(), 0.0) * 1000)
