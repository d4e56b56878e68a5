"""Contact sheets of synthetic data: hand (skin) on object (blue), so a person can judge them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import trimesh

from pipeline.data.grab import LEFT_HAND_IDS, RIGHT_HAND_IDS, iter_grab
from pipeline.data.obman import read_obman_meta
from pipeline.hand.layer import HandModel, model_with_template
from pipeline.hand.model_file import read_hand_model

_OBJECT = np.array([0.45, 0.6, 0.85])
_SKIN = np.array([0.90, 0.72, 0.60])


def scene(hand_v: np.ndarray, hand_f: np.ndarray, obj_v: np.ndarray, obj_f: np.ndarray):
    """Merged (vertices, faces, face colours) of a hand and an object."""
    v = np.concatenate([hand_v, obj_v])
    f = np.concatenate([hand_f, obj_f + len(hand_v)])
    colours = np.concatenate([np.tile(_SKIN, (len(hand_f), 1)), np.tile(_OBJECT, (len(obj_f), 1))])
    return v, f, colours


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
        mesh = trimesh.load(rec.object_mesh, process=False)
        grasp = int(np.argmax(own.any(1)))
        picks = np.unique(np.linspace(0, rec.num_frames - 1, frames).astype(int).tolist() + [grasp])[:frames + 1]
        model = model_with_template(data, rec.hand_template, rec.side)
        for i in picks:
            with torch.no_grad():
                out = model(torch.as_tensor(rec.global_orient[i:i + 1]), torch.as_tensor(rec.hand_pose[i:i + 1]),
                            transl=torch.as_tensor(rec.transl[i:i + 1]))
            hv = out.vertices[0].numpy()
            ov = mesh.vertices @ rec.object_rotation[i].T + rec.object_translation[i]
            panels.append((f"{rec.name} f{i}", *scene(hv, model.faces.numpy(), ov, mesh.faces)))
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
        mesh = trimesh.load(rec.object_mesh, process=False)
        ov = scale * mesh.vertices @ rec.object_rotation[0].T + rec.object_translation[0]
        model = models[rec.side]
        with torch.no_grad():
            out = model(torch.as_tensor(rec.global_orient), torch.as_tensor(rec.hand_pose),
                        betas=torch.as_tensor(rec.betas)[None], transl=torch.as_tensor(rec.transl))
        panels.append((f"{rec.object_name} ({rec.side})", *scene(out.vertices[0].numpy(), model.faces.numpy(), ov, mesh.faces)))
    return panels
