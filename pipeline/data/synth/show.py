"""Contact sheets of synthetic data: hand (skin) on object (blue), so a person can judge them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

import pandas as pd

from pipeline.data.grab import LEFT_HAND_IDS, RIGHT_HAND_IDS, iter_grab, read_grab_sequence
from pipeline.data.mesh_file import read_mesh
from pipeline.data.obman.meta_reader import read_obman_meta
from pipeline.data.records import DataFormatError
from pipeline.hand.layer import HandModel, model_with_template
from pipeline.hand.model_file import read_hand_model
from pipeline.hand.render import hand_and_object



def sequence_panels(grab_root: Path, model_path: Path, sequences: int, frames: int) -> list:
    data = read_hand_model(model_path)
    panels, seen = [], set()
    for rec in iter_grab(grab_root):
        if rec.name in seen or rec.contact is None:
            continue
        own = np.isin(rec.contact, RIGHT_HAND_IDS if rec.side == "right" else LEFT_HAND_IDS)
        if not own.any():
            continue
        seen.add(rec.name)
        mesh = read_mesh(rec.object_mesh)
        grasp = int(np.argmax(own.any(1)))
        picks = np.unique(np.linspace(0, rec.num_frames - 1, frames).astype(int).tolist() + [grasp])[:frames + 1]
        model = model_with_template(data, rec.hand_template, rec.side)
        for i in picks:
            with torch.no_grad():
                out = model(torch.as_tensor(rec.global_orient[i:i + 1]), torch.as_tensor(rec.hand_pose[i:i + 1]),
                            transl=torch.as_tensor(rec.transl[i:i + 1]))
            hv = out.vertices[0].numpy()
            ov = mesh.vertices @ rec.object_rotation[i].T + rec.object_translation[i]
            panels.append((f"{rec.name} f{i}", *hand_and_object(hv, model.faces.numpy(), ov, mesh.faces)))
        if len(seen) >= sequences:
            break
    return panels


def grasp_panels(obman_root: Path, model_path: Path, count: int) -> list:
    """``count`` grasps spread evenly over the train split's meta files."""
    data = read_hand_model(model_path)
    models = {side: HandModel(data, side=side, dtype=torch.float64) for side in ("right", "left")}
    files = sorted((obman_root / "train" / "meta").glob("*.pkl"))
    panels = []
    for f in [files[i] for i in np.unique(np.linspace(0, len(files) - 1, count).astype(int))] if files else []:
        rec, scale = read_obman_meta(f, hand_model_path=model_path)
        mesh = read_mesh(rec.object_mesh)
        ov = scale * mesh.vertices @ rec.object_rotation[0].T + rec.object_translation[0]
        model = models[rec.side]
        with torch.no_grad():
            out = model(torch.as_tensor(rec.global_orient), torch.as_tensor(rec.hand_pose),
                        betas=torch.as_tensor(rec.betas)[None], transl=torch.as_tensor(rec.transl))
        panels.append((f"{rec.object_name} ({rec.side})", *hand_and_object(out.vertices[0].numpy(), model.faces.numpy(), ov, mesh.faces)))
    return panels


def obman_sequence_files(root: Path) -> list[tuple[Path, str]]:
    """(npz path, acting side) of every kept sequence of an ``obman_seqs`` output folder
    (``manifest.parquet`` rows with ``written``), in the manifest's order."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such obman_seqs folder")
    manifest = root / "manifest.parquet"
    if not manifest.is_file():
        raise FileNotFoundError(f"{root}: no manifest.parquet (not an obman_seqs output folder)")
    try:
        rows = pd.read_parquet(manifest)
    except (OSError, ValueError) as exc:
        raise DataFormatError(f"{manifest}: unreadable manifest ({exc})") from None
    if not {"path", "side", "written"} <= set(rows.columns):
        raise DataFormatError(f"{manifest}: needs columns path, side, written")
    return [(root / r["path"], str(r["side"])) for _, r in rows[rows["written"]].iterrows()]


def obman_sequence_strip(root: Path, model_path: Path, index: int = 0, frames: int = 6) -> list:
    """Panels of one synthesized sequence (the ``index``-th kept one of ``root``) at
    ``frames`` evenly spaced frames from the first to the last: the hand closing in on the
    object and grasping it, as in the paper's Fig. 4. Panels are (title, vertices (V,3),
    faces (F,3), face colours (F,3)) in the world frame, metres."""
    files = obman_sequence_files(root)
    if not files:
        raise DataFormatError(f"{root}: no kept sequences to show")
    if not 0 <= index < len(files):
        raise DataFormatError(f"{root}: sequence index {index} out of range (0..{len(files) - 1})")
    if frames < 1:
        raise DataFormatError(f"frames must be at least 1, got {frames}")
    path, side = files[index]
    if not path.is_file():
        raise FileNotFoundError(f"{root}: manifest lists {path.relative_to(root)}, which is missing")
    rec = read_grab_sequence(path, side)
    mesh = read_mesh(rec.object_mesh)
    model = model_with_template(read_hand_model(model_path), rec.hand_template, rec.side)
    picks = np.unique(np.linspace(0, rec.num_frames - 1, frames).round().astype(int))
    with torch.no_grad():
        out = model(torch.as_tensor(rec.global_orient[picks]), torch.as_tensor(rec.hand_pose[picks]),
                    transl=torch.as_tensor(rec.transl[picks]))
    panels = []
    for k, i in enumerate(picks):
        ov = mesh.vertices @ rec.object_rotation[i].T + rec.object_translation[i]
        panels.append((f"{rec.name} f{i}", *hand_and_object(out.vertices[k].numpy(), model.faces.numpy(), ov, mesh.faces)))
    return panels
