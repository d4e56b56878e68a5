"""`gears evaluate` end to end on small generated files, and its one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gears.cli import main
from pipeline.evaluation.metrics import ObjectGeometry, evaluate_sequence
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.layer import HandModel
from tests.test_metrics import _palm_box

T = 3


@pytest.fixture()
def files(tmp_path, open_hand):
    """pred/gt hands over T frames on a box that turns and moves, both held rigidly to it;
    pred = gt moved 2 mm along the box's x axis."""
    model = HandModel(open_hand, dtype=torch.float64)
    with torch.no_grad():
        out = model(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64))
    v, j = out.vertices[0].numpy(), out.joints[0].numpy()
    box = _palm_box(v, 0.002)
    for _ in range(4):
        box = box.subdivide()  # vertices 2.5 mm apart: a contact map worth comparing
    local_mesh = box.copy()
    local_mesh.apply_translation(-box.bounds.mean(0))  # the file holds the mesh in its own frame
    orient = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2], [0.1, 0.3, 0.0]])
    transl = box.bounds.mean(0) + np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.02, 0.0]])
    rot = axis_angle_to_matrix(orient)
    # the hand follows the object rigidly: hand at frame t = R_t (v - c) + t_t
    c = box.bounds.mean(0)
    gt_v = np.einsum("tij,vj->tvi", rot, v - c) + transl[:, None]
    gt_j = np.einsum("tij,vj->tvi", rot, j - c) + transl[:, None]
    shift = np.einsum("tij,j->ti", rot, [0.002, 0.0, 0.0])[:, None]  # 2 mm along the object's x
    paths = {k: tmp_path / f"{k}.npz" for k in ("pred", "gt", "traj")}
    np.savez(paths["pred"], vertices=gt_v + shift, joints=gt_j + shift)
    np.savez(paths["gt"], vertices=gt_v, joints=gt_j, faces=open_hand.faces)
    np.savez(paths["traj"], object_transl=transl, object_orient=orient)
    paths["mesh"] = tmp_path / "box.ply"
    local_mesh.export(paths["mesh"])
    paths["expected"] = evaluate_sequence(gt_v + shift, gt_v, gt_j + shift, gt_j, open_hand.faces,
                                          ObjectGeometry.from_mesh(local_mesh), rot, transl)
    return paths


def _args(p, open_hand_path, out, **over):
    args = {"--pred": p["pred"], "--gt": p["gt"], "--object": p["mesh"], "--trajectory": p["traj"],
            "--model": open_hand_path, "--json": out}
    args.update(over)
    return ["evaluate"] + [str(x) for kv in args.items() for x in kv]


def test_evaluate_writes_the_metrics(files, open_hand_path, tmp_path, capsys):
    out = tmp_path / "res" / "metrics.json"
    assert main(_args(files, open_hand_path, out)) == 0
    assert str(out) in capsys.readouterr().out
    res = json.loads(out.read_text())
    assert res["mpjpe_mm"] == pytest.approx(2.0)
    assert res["mpjpe_mm_per_frame"] == pytest.approx([2.0] * T)
    assert res["mpjpe20_mm"] == pytest.approx(2.0)          # every joint, the wrist too, is 2 mm off
    exp = files["expected"]
    # C-IoU over the ground truth's contact frames (here every frame: the hand rests on the box)
    assert res["ciou_frame_set"] == "ground-truth contact frames" and res["ciou_frames"] == exp["ciou_frames"] == T
    for key in ("pd_mm", "iv_cm3", "ciou_pct"):
        assert res[key] == pytest.approx(exp[key]) and len(res[f"{key}_per_frame"]) == T
    # the hand rests in the box top the same way in every frame (it moves with the box)
    assert res["pd_mm_per_frame"] == pytest.approx([res["pd_mm_per_frame"][0]] * T, abs=1e-3)
    assert 0 < res["pd_mm"] <= 2.0 + 1e-3 and 0 < res["ciou_pct"] < 100


def _bad(tmp_path, name, **arrays):
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("case", ["frames", "shape", "nan", "missing", "mesh", "traj_frames"])
def test_evaluate_bad_input_is_one_line_naming_the_file(case, files, open_hand_path, tmp_path, capsys):
    gt = np.load(files["gt"])
    v, j = gt["vertices"], gt["joints"]
    if case == "frames":
        bad = _bad(tmp_path, "p.npz", vertices=v[:2], joints=j[:2])  # pred has 2 frames, gt 3
        over = {"--pred": bad}
        named = files["gt"]
    elif case == "shape":
        bad = _bad(tmp_path, "p.npz", vertices=v, joints=j[:, :16])
        over, named = {"--pred": bad}, bad
    elif case == "nan":
        vn = v.copy()
        vn[1, 5, 0] = np.nan
        bad = _bad(tmp_path, "g.npz", vertices=vn, joints=j)
        over, named = {"--gt": bad}, bad
    elif case == "missing":
        bad = _bad(tmp_path, "t.npz", object_transl=np.zeros((T, 3)))
        over, named = {"--trajectory": bad}, bad
    elif case == "mesh":
        bad = tmp_path / "broken.ply"
        bad.write_bytes(b"ply\nformat nonsense\n")
        over, named = {"--object": bad}, bad
    else:
        bad = _bad(tmp_path, "t.npz", object_transl=np.zeros((T + 1, 3)), object_orient=np.zeros((T + 1, 3)))
        over, named = {"--trajectory": bad}, bad
    out = tmp_path / "m.json"
    assert main(_args(files, open_hand_path, out, **over)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gears: error: ") and "\n" not in err and str(named) in err, err
    assert not out.exists()


def test_bench_metrics_prints_ms_per_frame(open_hand_path, capsys):
    assert main(["bench", "metrics", "--model", str(open_hand_path), "--frames", "4"]) == 0
    text = capsys.readouterr().out
    assert "ms per frame" in text and "all four" in text
    for name in ("sphere", "box", "cylinder", "capsule"):
        assert name in text
