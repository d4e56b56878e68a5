"""``gears example``: a small, ready-to-run input for ``gears predict`` — one object of the
object library and a wrist + object trajectory made by the data synthesizer
(:func:`pipeline.data.synth.mocap.synthesize_mocap`, the generator of the embedded
dataset), plus the synthesizer's own hand as ground truth.

Files written to the output folder (nothing else there is touched; an existing file of
these names is refused unless ``overwrite``):

- ``object.ply``: the object's mesh, metres, its own frame;
- ``trajectory.npz``: the ``gears predict --trajectory`` input (wrist_transl (T,3) the wrist
  joint, wrist_orient (T,3) MANO global orientation, object_transl (T,3), object_orient
  (T,3) axis-angle, fps);
- ``truth.npz``: the synthesized hand, vertices (T,V,3), joints (T,21,3), faces (F,3), for
  ``gears evaluate --gt`` and ``gears view --truth``.
"""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import numpy as np
import torch
import trimesh

from pipeline.atomic import atomic_write_bytes
from pipeline.data.grab import iter_grab
from pipeline.data.objects import read_index, read_object_mesh
from pipeline.data.synth.mocap import MocapParams, synthesize_mocap
from pipeline.errors import UserError
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import model_with_template
from pipeline.hand.model_file import read_hand_model

EXAMPLE_FILES = ("object.ply", "trajectory.npz", "truth.npz")


class ExampleError(UserError):
    """An example that cannot be made: no object library, an unknown object, files in the way."""


def _npz_bytes(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def write_example(out_dir: str | Path, objects_dir: str | Path, object_name: str, hand_path: str | Path,
                  side: str = "right", seed: int = 7, overwrite: bool = False) -> dict[str, Path]:
    """Synthesize one ``side``-hand sequence on ``object_name`` of the library ``objects_dir``
    (the objects stage's data/objects) with the hand model ``hand_path`` and write the
    example's files (module docstring) into ``out_dir``; returns {file name: path}."""
    out_dir, objects_dir = Path(out_dir), Path(objects_dir)
    if not (objects_dir / "index.parquet").is_file():
        raise ExampleError(f"{objects_dir}: no object library here (run `make repro`, or pass --objects)")
    names = sorted(read_index(objects_dir)["name"])
    if object_name not in names:
        raise ExampleError(f"{objects_dir}: no object {object_name!r}; there are {', '.join(names)}")
    clash = [name for name in EXAMPLE_FILES if (out_dir / name).exists()]
    if clash and not overwrite:
        raise ExampleError(f"{out_dir}: already holds {', '.join(clash)} (pass --overwrite to replace them)")
    hand_data = read_hand_model(hand_path)
    left = side == "left"
    params = MocapParams(seed=seed, sequences_per_train_object=1, sequences_per_heldout_object=1,
                         left_fraction=1.0 if left else 0.0, release_fraction=0.0, workers=1,
                         objects=(object_name,))
    with tempfile.TemporaryDirectory(prefix="gears-example-") as tmp:
        rows = synthesize_mocap(objects_dir, hand_path, tmp, params)
        if not rows["written"].any():
            raise ExampleError(f"{object_name}: the synthesizer found no grasp with seed {seed}; try another --seed")
        record = next(iter_grab(tmp, sides=(side,)))
    model = model_with_template(hand_data, record.hand_template, side=side)
    with torch.no_grad():
        hand = model(*(torch.as_tensor(x, dtype=torch.float64) for x in (record.global_orient, record.hand_pose)),
                     None, torch.as_tensor(record.transl, dtype=torch.float64))
    joints, vertices = hand.joints.numpy(), hand.vertices.numpy()
    faces = model.faces.numpy().astype(np.int64)
    mesh = read_object_mesh(objects_dir, object_name)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {name: out_dir / name for name in EXAMPLE_FILES}
    atomic_write_bytes(paths["object.ply"], trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    atomic_write_bytes(paths["trajectory.npz"], _npz_bytes(
        wrist_transl=joints[:, 0], wrist_orient=record.global_orient,
        object_transl=record.object_translation, object_orient=matrix_to_axis_angle(record.object_rotation),
        fps=np.float64(record.fps)))
    atomic_write_bytes(paths["truth.npz"], _npz_bytes(vertices=vertices.astype(np.float32),
                                                      joints=joints.astype(np.float32), faces=faces))
    return paths
