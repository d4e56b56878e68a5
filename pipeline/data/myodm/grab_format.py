"""A take with its fitted hand written in GRAB's layout, so the pipeline reads it like any GRAB tree.

Layout under the output root (paths in the files relative to it, as GRAB's)::

    grab/s_myo/{object}_{action}.npz                       one take: right hand, object, contact
    tools/subject_meshes/myohand/{object}_{action}_rhand.ply  the take's shaped hand template (vtemp)
    tools/object_meshes/contact_meshes/{object}.ply          the object library's mesh, byte for byte

Every take gets its own template, the hand model's template with the take's fitted shape
applied (GRAB gives each subject's the same way), so ``fullpose``, ``global_orient`` and
``transl`` rebuild the fitted hand with zero betas. There is no left hand: the frames stage
reads the right one only. ``contact['object']`` marks the object vertices within
``threshold`` of the hand's surface with the GRAB id of the hand part nearest them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pipeline.atomic import atomic_path
from pipeline.data.grab import grab_hand_entry, grab_object_entry, hand_part_id, write_npz_deterministic

SUBJECT = "s_myo"
GENDER = "myohand"
GRAB_FPS_KEY = "framerate"


def take_paths(name: str, object_name: str) -> dict[str, str]:
    """The relative paths of one take's files: ``npz``, ``vtemp`` and ``object_mesh``."""
    return {"npz": f"grab/{SUBJECT}/{name}.npz", "vtemp": f"tools/subject_meshes/{GENDER}/{name}_rhand.ply",
            "object_mesh": f"tools/object_meshes/contact_meshes/{object_name}.ply"}


def contact_ids(object_vertices: np.ndarray, hand_vertices: np.ndarray, hand_parts: np.ndarray,
                threshold: float) -> np.ndarray:
    """GRAB contact map: object_vertices (N,3) and hand_vertices (T,V,3) in the object's
    frame (m), hand_parts (V,) the MANO joint (0..15) each hand vertex belongs to ->
    (T,N) int8, the right hand's GRAB id of the nearest hand part for object vertices within
    ``threshold`` m of a hand vertex, else 0."""
    ids = np.array([hand_part_id("right", j) for j in range(16)], dtype=np.int8)[hand_parts]
    out = np.zeros((len(hand_vertices), len(object_vertices)), np.int8)
    for t, verts in enumerate(hand_vertices):
        dist, nearest = cKDTree(verts).query(object_vertices, distance_upper_bound=threshold)
        hit = np.isfinite(dist)
        out[t, hit] = ids[nearest[hit]]
    return out


def write_take(root: str | Path, name: str, object_name: str, action: str, fps: float, global_orient: np.ndarray,
               hand_pose: np.ndarray, transl: np.ndarray, template: np.ndarray, faces: np.ndarray,
               components: np.ndarray, object_rotation: np.ndarray, object_translation: np.ndarray,
               object_mesh_file: str | Path, contact: np.ndarray) -> Path:
    """Write one take (module docstring) under ``root``; every file atomically. global_orient
    (T,3), hand_pose (T,45) axis-angle (flat_hand_mean), transl (T,3) m: the right hand with
    the shaped ``template`` (V,3) and zero betas; components (45,45): the hand model's PCA
    basis (GRAB's 24-coefficient ``hand_pose``); object_rotation (T,3,3), object_translation
    (T,3): the library mesh (``object_mesh_file``, copied) at ``R_t v + t_t``; contact (T,N).
    Returns the npz's path."""
    root = Path(root)
    paths = take_paths(name, object_name)
    with atomic_path(root / paths["vtemp"]) as tmp:
        mesh = trimesh.Trimesh(np.asarray(template, np.float64), np.asarray(faces), process=False)
        tmp.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    mesh_out = root / paths["object_mesh"]
    if not mesh_out.is_file():
        with atomic_path(mesh_out) as tmp:
            tmp.write_bytes(Path(object_mesh_file).read_bytes())
    t = len(global_orient)
    arrays = {"gender": GENDER, "sbj_id": SUBJECT, "obj_name": object_name, "motion_intent": action,
              GRAB_FPS_KEY: np.float64(fps), "n_frames": np.int64(t), "n_comps": np.int64(24),
              "rhand": grab_hand_entry(global_orient, hand_pose, transl, components, paths["vtemp"]),
              "object": grab_object_entry(object_rotation, object_translation, paths["object_mesh"], "object_mesh"),
              "contact": {"object": contact}, "synthetic": False}
    write_npz_deterministic(root / paths["npz"], arrays)
    return root / paths["npz"]
