"""FCL broad phase: mesh-mesh collision and the candidate-triangle cut."""

from __future__ import annotations

import numpy as np
import trimesh

from pipeline.evaluation.collision import mesh_collision_object, meshes_collide, surface_candidate_triangles
from pipeline.geometry.object_field import ObjectField


def _obj(mesh: trimesh.Trimesh, offset=(0.0, 0.0, 0.0)):
    return mesh_collision_object(mesh.vertices + np.asarray(offset), mesh.faces)


def test_boxes_collide_when_they_overlap_and_not_when_apart():
    box = trimesh.creation.box((0.02, 0.02, 0.02))
    a = _obj(box)
    assert meshes_collide(a, _obj(box, (0.015, 0.0, 0.0)))
    assert not meshes_collide(a, _obj(box, (0.0201, 0.0, 0.0)))
    # containment: no crossing triangles (callers test containment themselves)
    assert not meshes_collide(_obj(trimesh.creation.box((0.1, 0.1, 0.1))), a)


def test_candidate_triangles_keep_every_crossing_triangle():
    rng = np.random.default_rng(0)
    target = trimesh.creation.icosphere(3, 0.03)
    field = ObjectField(target)
    target_obj = mesh_collision_object(target.vertices, target.faces)
    probe = trimesh.creation.icosphere(2, 0.015)
    kept_fraction = []
    for _ in range(12):
        v = probe.vertices + rng.uniform(-0.045, 0.045, 3)
        bound = np.abs(field.signed_distance(v))  # exact distances are valid lower bounds
        keep = surface_candidate_triangles(v, probe.faces, bound)
        full = meshes_collide(mesh_collision_object(v, probe.faces), target_obj)
        cut = len(keep) > 0 and meshes_collide(mesh_collision_object(v, probe.faces[keep]), target_obj)
        assert full == cut
        # every triangle that crosses on its own is kept
        for k in range(len(probe.faces)):
            if k not in set(keep.tolist()):
                assert not meshes_collide(mesh_collision_object(v, probe.faces[k:k + 1]), target_obj)
        kept_fraction.append(len(keep) / len(probe.faces))
    assert max(kept_fraction) < 0.5  # the cut is worth making
