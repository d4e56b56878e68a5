"""Independent reading of a GRAB-format tree: GRAB's recipe (np.load + .item()), smplx.MANO
with the subject's vtemp, GRAB's object formula (v @ R + t). Used by the tests, and runnable:

    python -m tests.grab_check DATA_ROOT MODEL_DIR [EVERY]   # MODEL_DIR: MANO_RIGHT.pkl, MANO_LEFT.pkl
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import open3d as o3d
import smplx
import torch
import trimesh
from scipy.spatial.transform import Rotation

RIGHT_IDS = (22,) + tuple(range(41, 56))
LEFT_IDS = (21,) + tuple(range(26, 41))


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.faces))
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(legacy))
    flat = points.reshape(-1, 3).astype(np.float32)
    return scene.compute_signed_distance(o3d.core.Tensor(flat), nsamples=3).numpy().reshape(points.shape[:-1])


def check_sequence(root: Path, npz: Path, model_dir: Path) -> dict:
    """Per-sequence facts: which hand acts, closest hand-object distance (m, negative =
    inside) per frame, the frames with this hand's contact, the object translations."""
    data = np.load(npz, allow_pickle=True)
    contact = data["contact"].item()["object"]
    side = "right" if np.isin(contact, RIGHT_IDS).any() else "left"
    hand = data["rhand" if side == "right" else "lhand"].item()
    obj = data["object"].item()
    vtemp = np.asarray(trimesh.load(root / hand["vtemp"], process=False).vertices)
    layer = smplx.MANO(str(model_dir / ("MANO_RIGHT.pkl" if side == "right" else "MANO_LEFT.pkl")),
                       is_rhand=side == "right", use_pca=False, flat_hand_mean=True, v_template=vtemp,
                       dtype=torch.float64, batch_size=1)
    p = {k: torch.as_tensor(np.asarray(v), dtype=torch.float64) for k, v in hand["params"].items()}
    with torch.no_grad():
        verts = layer(global_orient=p["global_orient"], hand_pose=p["fullpose"], transl=p["transl"],
                      betas=torch.zeros(len(p["transl"]), 10, dtype=torch.float64)).vertices.numpy()
    rot = Rotation.from_rotvec(np.asarray(obj["params"]["global_orient"], np.float64)).as_matrix()
    t = np.asarray(obj["params"]["transl"], np.float64)
    mesh = trimesh.load(root / obj["object_mesh"], process=False)
    local = np.einsum("tvj,tij->tvi", verts - t[:, None], rot)   # (x - t) @ R^T
    own = np.isin(contact, RIGHT_IDS if side == "right" else LEFT_IDS).any(1)
    other = np.isin(contact, LEFT_IDS if side == "right" else RIGHT_IDS).any()
    return {"side": side, "closest": signed_distance(mesh, local).min(1), "contact_frames": np.nonzero(own)[0],
            "other_hand_contact": bool(other), "object_transl": t}


def summarize(root: Path, model_dir: Path, every: int = 1) -> dict:
    files = sorted(root.glob("grab/s*/*.npz"))[::every]
    grasp_closest, grasp_pen, before = [], [], []
    for f in files:
        r = check_sequence(root, f, model_dir)
        g = r["contact_frames"]
        grasp_closest.append(r["closest"][g].max() * 1e3)
        grasp_pen.append(max(0.0, -r["closest"][g].min()) * 1e3)
        before.append(r["closest"][: g[0] // 2].min() * 1e3)
    q = lambda a: {"median": float(np.median(a)), "max": float(np.max(a)), "min": float(np.min(a))}  # noqa: E731
    return {"sequences": len(files), "grasp_frames_worst_closest_mm": q(grasp_closest),
            "grasp_penetration_mm": q(grasp_pen), "first_half_of_approach_closest_mm": q(before)}


if __name__ == "__main__":
    import json

    every = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    print(json.dumps(summarize(Path(sys.argv[1]), Path(sys.argv[2]), every), indent=2))
