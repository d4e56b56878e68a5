"""`gears predict` end to end with saved known-output models and a primitive mesh, and its
one-line errors (exit 2)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from model.model_io import save_model
from pipeline.cli import main
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import HandModel
from tests.oracle_models import oracle_init_net, zero_disp_net
from tests.test_inference import known_hand


@pytest.fixture()
def inputs(tmp_path, open_hand, open_hand_path):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    traj, mesh, gt_v, gt_j, local = known_hand(open_hand, "left", frames=61, fps=60.0)
    models = tmp_path / "models"
    save_model(oracle_init_net(local), models / "init.pt")
    save_model(zero_disp_net(HandModel(open_hand)), models / "disp.pt")
    arrays = {"wrist_transl": traj.wrist_pos, "wrist_orient": traj.wrist_orient, "object_transl": traj.object_transl,
              "object_orient": matrix_to_axis_angle(traj.object_rot), "fps": traj.fps}
    np.savez(tmp_path / "traj.npz", **arrays)
    mesh.export(tmp_path / "box.stl")
    yield {"dir": tmp_path, "models": models, "arrays": arrays, "gt_v": gt_v, "gt_j": gt_j, "hand": open_hand_path}
    torch.set_num_threads(threads)


def _args(p, out, **over):
    args = {"--trajectory": p["dir"] / "traj.npz", "--object": p["dir"] / "box.stl", "--out": out,
            "--side": "left", "--model": p["models"], "--hand": p["hand"], "--params": p["dir"] / "params.yaml"}
    args.update(over)
    (p["dir"] / "params.yaml").write_text("predict:\n  seed: 0\n")
    return ["predict"] + [str(x) for kv in args.items() if kv[1] is not None for x in kv]


@pytest.mark.parametrize("project_params", [False, True])
def test_predict_without_params_reads_the_projects_or_the_defaults(inputs, tmp_path, monkeypatch, project_params):
    monkeypatch.chdir(tmp_path)                     # no --params: ./params.yaml when there is one
    if project_params:
        (tmp_path / "params.yaml").write_text("predict:\n  seed: 0\n")
    out = tmp_path / "out"
    assert main(_args(inputs, out, **{"--params": None})) == 0
    with np.load(out / "hands.npz") as data:
        err = np.linalg.norm(data["joints"] - inputs["gt_j"], axis=-1) * 1e3
        assert err.mean() < 0.5, err.mean()


def test_predict_writes_hands_and_meshes(inputs, capsys):
    out = inputs["dir"] / "out"
    assert main(_args(inputs, out)) == 0
    assert "61 frames (left hand, 60 fps)" in capsys.readouterr().out
    with np.load(out / "hands.npz") as data:
        assert data["joints"].shape == (61, 21, 3) and data["vertices"].shape == inputs["gt_v"].shape
        assert data["global_orient"].shape == (61, 3) and data["hand_pose"].shape == (61, 45)
        assert data["betas"].shape == (10,) and data["transl"].shape == (61, 3)
        err = np.linalg.norm(data["joints"] - inputs["gt_j"], axis=-1) * 1e3
        assert err.mean() < 0.5, err.mean()
        faces = data["faces"]
    plys = sorted((out / "meshes").glob("hand_*.ply"))
    assert len(plys) == 61
    mesh = trimesh.load(plys[10], process=False)
    np.testing.assert_allclose(mesh.vertices, np.load(out / "hands.npz")["vertices"][10], atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, faces)


@pytest.mark.parametrize("case, message", [
    ("nan", "'wrist_orient' contains NaN"),
    ("length", "'object_transl' has shape (60, 3), expected (61, 3)"),
    ("mesh", "unknown mesh format '.xyz'"),
    ("model", "init.pt: model file not found"),
])
def test_predict_bad_inputs_give_one_line_errors(inputs, capsys, case, message):
    p = inputs
    over = {}
    arrays = dict(p["arrays"])
    if case == "nan":
        arrays["wrist_orient"] = arrays["wrist_orient"].copy()
        arrays["wrist_orient"][3, 1] = np.nan
    if case == "length":
        arrays["object_transl"] = arrays["object_transl"][:-1]
    np.savez(p["dir"] / "traj.npz", **arrays)
    if case == "mesh":
        (p["dir"] / "box.xyz").write_text("0 0 0\n")
        over["--object"] = p["dir"] / "box.xyz"
    if case == "model":
        over["--model"] = p["dir"] / "nowhere"
    assert main(_args(p, p["dir"] / "out", **over)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gears: error: ") and message in err and "\n" not in err, err
    assert not (p["dir"] / "out").exists()
