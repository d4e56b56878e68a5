"""`gears data show --obman-seq`: one synthesized sequence drawn as a strip of frames."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
import trimesh
from PIL import Image

from gears.cli import main
from pipeline.data.obman.meta_writer import write_obman_meta
from pipeline.data.records import StaticGrasp
from pipeline.data.synth.obman_seqs import ObmanSeqParams, _Context, _run_grasps
from pipeline.data.synth.show import obman_sequence_strip
from pipeline.hand.layer import HandModel

FRAMES = 12


@pytest.fixture(scope="module")
def one_sequence(open_hand, open_hand_path, tmp_path_factory):
    """An obman_seqs folder with one kept sequence (palm onto a ball) and its manifest;
    returns (folder, the grasp's hand vertices (V,3) = the last frame's)."""
    tmp = tmp_path_factory.mktemp("obman_seq")
    model = HandModel(open_hand, dtype=torch.float64)
    pose = open_hand.hands_mean * 0.5
    with torch.no_grad():
        out = model(torch.zeros(1, 3, dtype=torch.float64), torch.as_tensor(pose)[None])
    v, j = out.vertices[0].numpy(), out.joints[0].numpy()
    lowest = v[np.argsort(v[:, 1])[:30]].mean(0)
    transl = -lowest + (0.0, 0.031, 0.0)
    mesh_path = tmp / "objects" / "ball.ply"
    mesh_path.parent.mkdir()
    trimesh.creation.icosphere(3, 0.03).export(mesh_path)
    grasp = StaticGrasp("ball", mesh_path, "right", np.zeros(3), pose, np.zeros(10), transl, v + transl, j + transl)
    meta = tmp / "grasps" / "train" / "meta" / "00000000.pkl"
    write_obman_meta(meta, grasp, 1.0, np.random.default_rng(0), "train", hand_components=open_hand.hands_components)
    ctx = _Context(open_hand, tmp / "seqs", ObmanSeqParams(frames=FRAMES, iv_threshold_cm3=1000.0, workers=1),
                   0.003, str(open_hand_path))
    rows = _run_grasps(ctx, [(0, str(meta))])
    assert rows[0]["written"]
    pd.DataFrame(rows).to_parquet(ctx.out_root / "manifest.parquet", index=False)
    return ctx.out_root, v + transl


def test_strip_panels_run_from_the_start_to_the_grasp(one_sequence, open_hand_path):
    root, grasp_vertices = one_sequence
    panels = obman_sequence_strip(root, open_hand_path, index=0, frames=4)
    assert [p[0].rsplit(" f", 1)[1] for p in panels] == ["0", "4", "7", "11"]  # evenly spaced, both ends
    n_hand = len(grasp_vertices)
    # the last panel's hand is the grasp (float32 storage), resting on the ball; the first
    # starts 12 x 3 mm back along the palm normal (from a perturbed rotation and pose)
    np.testing.assert_allclose(panels[-1][1][:n_hand], grasp_vertices, atol=2e-5)
    gaps = [np.linalg.norm(p[1][:n_hand], axis=1).min() - 0.03 for p in panels]
    assert gaps[-1] < 0.003 and gaps[0] > 0.015
    # the ball rests at the origin of the world in every panel (object vertices follow the hand's)
    for _, v, f, colours in panels:
        ball = v[n_hand:]
        assert np.allclose(np.linalg.norm(ball, axis=1), 0.03, atol=1e-6)
        assert len(colours) == len(f)


def test_show_writes_a_png_strip(one_sequence, open_hand_path, tmp_path, capsys):
    root, _ = one_sequence
    out = tmp_path / "strip.png"
    assert main(["data", "show", "--obman-seq", str(root), "--hand", str(open_hand_path),
                 "--out", str(out), "--frames", "5"]) == 0
    assert str(out) in capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert 10_000 < out.stat().st_size < 5_000_000
    with Image.open(out) as im:
        width, height = im.size
        pixels = np.asarray(im.convert("RGB"), dtype=float)
    assert width == pytest.approx(5 * height, rel=0.05)  # five square panels side by side
    # the hand's skin and the object's blue are both drawn
    skin = np.all(np.abs(pixels / 255 - (0.90, 0.72, 0.60)) < 0.2, axis=-1).mean()
    blue = ((pixels[..., 2] > pixels[..., 0] + 40) & (pixels[..., 2] > 100)).mean()
    assert skin > 1e-3 and blue > 1e-3


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("gears: error:") and "\n" not in err and "Traceback" not in err
    return err


def test_show_bad_inputs_give_one_line_errors(one_sequence, open_hand_path, tmp_path, capsys):
    root, _ = one_sequence
    base = ["data", "show", "--hand", str(open_hand_path), "--out", str(tmp_path / "x.png")]
    missing = tmp_path / "nowhere"
    assert main(base + ["--obman-seq", str(missing)]) == 2
    assert str(missing) in _error_line(capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(base + ["--obman-seq", str(empty)]) == 2
    assert "manifest.parquet" in _error_line(capsys)
    assert main(base + ["--obman-seq", str(root), "--index", "3"]) == 2
    assert "out of range" in _error_line(capsys)
    broken = tmp_path / "broken"
    broken.mkdir()
    pd.DataFrame({"path": ["grab/s1/gone.npz"], "side": ["right"], "written": [True]}).to_parquet(broken / "manifest.parquet")
    assert main(base + ["--obman-seq", str(broken)]) == 2
    assert "gone.npz" in _error_line(capsys)
    (broken / "manifest.parquet").write_text("not parquet")
    assert main(base + ["--obman-seq", str(broken)]) == 2
    assert "manifest" in _error_line(capsys)
    assert not (tmp_path / "x.png").exists()
