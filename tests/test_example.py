"""`gears example`: a synthesized, ready-to-run gears predict input with its true hand."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh

from gears.cli import main
from model.trajectory import read_trajectory_file
from pipeline.data.user_files import read_hand_sequence


def test_the_example_is_a_predict_input_whose_true_hand_grasps_the_object(tiny_mocap, open_hand_path, tmp_path,
                                                                          capsys):
    library, out = tiny_mocap.parent / "objects", tmp_path / "example"
    args = ["example", "--out", str(out), "--objects", str(library), "--object", "box_flat", "--hand",
            str(open_hand_path)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert f"gears predict --trajectory {out / 'trajectory.npz'}" in printed and "gears view" in printed
    traj = read_trajectory_file(out / "trajectory.npz")
    verts, joints, faces = read_hand_sequence(out / "truth.npz", frames=traj.num_frames)
    assert traj.fps > 0 and traj.num_frames > 30
    np.testing.assert_allclose(joints[:, 0], traj.wrist_pos, atol=1e-6)          # the wrist is the true one
    mesh = trimesh.load(out / "object.ply", process=False)
    # the true hand comes to the object and holds it: in some frame a hand vertex lies within
    # 3 mm of the surface (open3d's distance query), and it starts farther than 2 cm away
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    dist = []
    for t in range(traj.num_frames):
        local = (verts[t] - traj.object_transl[t]) @ traj.object_rot[t]             # into the object's frame
        dist.append(scene.compute_distance(o3d.core.Tensor(local.astype(np.float32))).numpy().min())
    assert min(dist) < 0.003 and dist[0] > 0.02, (min(dist), dist[0])
    # a second run does not overwrite the files without --overwrite; an unknown object is named
    assert main(args) == 2
    assert "already holds object.ply, trajectory.npz, truth.npz (pass --overwrite" in capsys.readouterr().err
    assert main(args + ["--overwrite"]) == 0
    capsys.readouterr()
    assert main(args[:-4] + ["--object", "teapot", "--hand", str(open_hand_path), "--overwrite"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"gears: error: {library}: no object 'teapot'; there are box_flat, cylinder_can", err


def test_the_example_needs_an_object_library(tmp_path, capsys):
    assert main(["example", "--out", str(tmp_path / "ex"), "--objects", str(tmp_path / "none")]) == 2
    assert "no object library here (run `make repro`, or pass --objects)" in capsys.readouterr().err


def test_the_readme_quick_start_is_three_gears_commands_the_cli_accepts():
    """The README's quick start: make the example, predict on it, view the result, with the
    files each writes read by the next (the whole path is run by hand on a fresh clone)."""
    import re
    import shlex
    from pathlib import Path

    from gears.cli import build_parser, cmd_example, cmd_predict, cmd_view

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"## Quick start[^\n]*\n.*?```bash\n(.*?)```", text, re.S).group(1)
    lines = [shlex.split(line, comments=True) for line in block.strip().splitlines()]
    assert [line[:2] for line in lines] == [["gears", "example"], ["gears", "predict"], ["gears", "view"]]
    example, predict, view = (build_parser().parse_args(line[1:]) for line in lines)
    assert (example.func, predict.func, view.func) == (cmd_example, cmd_predict, cmd_view)
    out = Path(example.out)
    assert (Path(predict.trajectory), Path(predict.object)) == (out / "trajectory.npz", out / "object.ply")
    assert predict.video and Path(view.out_dir) == Path(predict.out) and Path(view.truth) == out / "truth.npz"
