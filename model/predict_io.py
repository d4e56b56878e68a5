"""What ``gears predict`` reads (models, params) and writes (hands.npz + per-frame meshes).

Output directory layout (written into a temporary sibling and swapped in atomically):

- ``hands.npz``: ``joints`` (T,21,3), ``vertices`` (T,V,3), ``global_orient`` (T,3),
  ``hand_pose`` (T,45), ``betas`` (10,), ``transl`` (T,3) at the input's frame rate for the
  input's side (a left hand's params are for the mirrored right model), plus ``faces``
  (F,3), ``network_joints`` and ``init_joints`` (T,21,3), ``fps``; metres, radians.
- ``meshes/hand_{t:05d}.ply``: the hand of frame t (any mesh viewer opens them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from model.inference import GearsPredictor, InferenceParams, Prediction
from model.model_io import ModelFileError, load_model
from pipeline.atomic import atomic_dir
from pipeline.hand.layer import load_hand_model


def load_predictor(model_dir: str | Path, hand_path: str | Path, params: InferenceParams) -> GearsPredictor:
    """The predictor from ``model_dir/init.pt`` and ``model_dir/disp.pt`` and a right-hand
    MANO-format file; a missing file is a :class:`ModelFileError` naming it."""
    model_dir = Path(model_dir)
    nets = []
    for name in ("init.pt", "disp.pt"):
        path = model_dir / name
        if not path.is_file():
            raise ModelFileError(f"{path}: model file not found (train it with dvc repro, or pass --model DIR)")
        nets.append(load_model(path))
    return GearsPredictor(nets[0], nets[1], load_hand_model(hand_path), params)


def write_prediction(pred: Prediction, out_dir: str | Path, meshes: bool = True) -> Path:
    """Write ``hands.npz`` (and ``meshes/hand_*.ply`` when ``meshes``) into ``out_dir``."""
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as tmp:
        np.savez(tmp / "hands.npz", joints=pred.joints.astype(np.float32), vertices=pred.vertices.astype(np.float32),
                 global_orient=pred.global_orient.astype(np.float32), hand_pose=pred.hand_pose.astype(np.float32),
                 betas=pred.betas.astype(np.float32), transl=pred.transl.astype(np.float32), faces=pred.faces,
                 network_joints=pred.network_joints.astype(np.float32),
                 init_joints=pred.init_joints.astype(np.float32), fps=np.float64(pred.fps))
        if meshes:
            (tmp / "meshes").mkdir()
            for t, verts in enumerate(pred.vertices):
                trimesh.Trimesh(verts, pred.faces, process=False).export(tmp / "meshes" / f"hand_{t:05d}.ply")
    return out_dir / "hands.npz"
