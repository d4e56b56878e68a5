"""What ``gears predict`` writes (hands.npz + per-frame meshes; it reads its models with
:func:`model.trained_predictor.load_predictor`).

Output directory layout (files only ``gears predict`` writes; anything else in the directory is
left alone):

- ``hands.npz``: ``joints`` (T,21,3), ``vertices`` (T,V,3), ``global_orient`` (T,3),
  ``hand_pose`` (T,45), ``betas`` (10,), ``transl`` (T,3) at the input's frame rate for the
  input's side (a left hand's params are for the mirrored right model), plus ``faces``
  (F,3), ``network_joints`` and ``init_joints`` (T,21,3), ``fps``; and what the hand was
  predicted for, so the directory is self-contained (``gears view`` plays it): ``object_vertices``
  (N,3) and ``object_faces`` (M,3) the mesh in its own frame, ``object_rot`` (T,3,3) and
  ``object_transl`` (T,3) its pose per frame, ``object_name``; metres, radians.
- ``meshes/hand_{t:05d}.ply``: the hand of frame t (any mesh viewer opens them).

``meshes/`` is built in a temporary sibling and swapped in whole (:func:`pipeline.atomic.atomic_dir`),
then ``hands.npz`` is written atomically: every moment, the directory holds a complete set of
meshes. A ``meshes/`` folder holding anything but ``hand_*.ply`` files is refused before writing
(:class:`OutputDirError`): it is not ours to replace. No other file in the directory is touched.
"""

from __future__ import annotations

import io
import re
import shutil
from pathlib import Path

import numpy as np
import trimesh

from model.predictor import Prediction
from model.trajectory import Trajectory
from pipeline.atomic import atomic_dir, atomic_write_bytes
from pipeline.errors import UserError

MESH_NAME = re.compile(r"^hand_\d{5}\.ply$")


class OutputDirError(UserError):
    """An output directory whose ``meshes/`` holds files ``gears predict`` did not write."""


def check_output_dir(out_dir: str | Path) -> None:
    """Refuse ``out_dir`` when its ``meshes/`` holds anything but ``hand_NNNNN.ply`` files."""
    meshes = Path(out_dir) / "meshes"
    if meshes.is_dir():
        foreign = sorted(p.name for p in meshes.iterdir() if not (p.is_file() and MESH_NAME.match(p.name)))
        if foreign:
            raise OutputDirError(f"{meshes}: holds files gears predict did not write ({', '.join(foreign[:3])}"
                                 f"{', ...' if len(foreign) > 3 else ''}); choose another --out")
    elif meshes.exists():
        raise OutputDirError(f"{meshes}: exists and is not a folder; choose another --out")


def write_prediction(pred: Prediction, out_dir: str | Path, trajectory: Trajectory, mesh: trimesh.Trimesh,
                     object_name: str, meshes: bool = True) -> Path:
    """Write ``hands.npz`` (and ``meshes/hand_*.ply`` when ``meshes``) into ``out_dir``: the
    prediction ``pred`` for the object ``mesh`` moving along ``trajectory`` (both as given to the
    predictor, same frames). Files there that this function did not write are never touched
    (see the module docstring)."""
    if trajectory.num_frames != len(pred.vertices):
        raise ValueError(f"{trajectory.num_frames} trajectory frames for a prediction of {len(pred.vertices)}")
    out_dir = Path(out_dir)
    check_output_dir(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if meshes:
        with atomic_dir(out_dir / "meshes") as tmp:
            for t, verts in enumerate(pred.vertices):
                trimesh.Trimesh(verts, pred.faces, process=False).export(tmp / f"hand_{t:05d}.ply")
    elif (out_dir / "meshes").is_dir():   # an earlier prediction's meshes (checked: only ours) no longer match
        shutil.rmtree(out_dir / "meshes")
    buffer = io.BytesIO()
    np.savez(buffer, joints=pred.joints.astype(np.float32), vertices=pred.vertices.astype(np.float32),
             global_orient=pred.global_orient.astype(np.float32), hand_pose=pred.hand_pose.astype(np.float32),
             betas=pred.betas.astype(np.float32), transl=pred.transl.astype(np.float32), faces=pred.faces,
             network_joints=pred.network_joints.astype(np.float32),
             init_joints=pred.init_joints.astype(np.float32), fps=np.float64(pred.fps),
             object_vertices=np.asarray(mesh.vertices, np.float32), object_faces=np.asarray(mesh.faces, np.int64),
             object_rot=np.asarray(trajectory.object_rot, np.float32),
             object_transl=np.asarray(trajectory.object_transl, np.float32), object_name=np.str_(object_name))
    atomic_write_bytes(out_dir / "hands.npz", buffer.getvalue())
    return out_dir / "hands.npz"
