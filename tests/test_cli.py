"""The `gears hand` commands."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys

import numpy as np
from matplotlib.image import imread

from gears.cli import main
from pipeline.hand.model_file import read_hand_model


def test_hand_export_writes_a_loadable_model(tmp_path, open_hand, capsys):
    out = tmp_path / "sub" / "open_hand.pkl"
    assert main(["hand", "export", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    np.testing.assert_array_equal(read_hand_model(out).v_template, open_hand.v_template)


def test_hand_render_draws_a_png(tmp_path, open_hand_path):
    out = tmp_path / "hand.png"
    assert main(["hand", "render", "--model", str(open_hand_path), "--out", str(out)]) == 0
    img = imread(out)
    assert img.shape[0] > 300 and img.shape[1] > 4 * 300
    # not blank: a good share of pixels is drawn (skin), not background
    drawn = (np.abs(img[..., :3] - 1.0).sum(-1) > 0.1).mean()
    assert drawn > 0.05


def test_malicious_model_is_a_one_line_error(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    bad = tmp_path / "MANO_RIGHT.pkl"
    bad.write_bytes(pickle.dumps({"v_template": Evil()}))
    proc = subprocess.run([sys.executable, "-m", "gears.cli", "hand", "render", "--model", str(bad),
                           "--out", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "refused" in lines[0]
    assert not marker.exists() and not (tmp_path / "x.png").exists()


def test_hand_info_reports_measurements(open_hand_path, capsys):
    import json

    assert main(["hand", "info", "--model", str(open_hand_path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert 0.17 <= info["hand_length_m"] <= 0.20 and info["watertight"] and not info["self_intersecting"]


def test_every_benchmark_is_a_gears_bench_command():
    from gears.cli import build_parser

    parser = build_parser()
    for name in ("sensors", "metrics", "predict", "train", "pools", "render"):
        assert parser.parse_args(["bench", name]).func.__name__ == f"cmd_bench_{name}"


def test_bench_pools_times_both_start_methods_for_every_pool(capsys):
    from gears.bench.pools import run_pool_bench

    runs = run_pool_bench(pools=2, workers=2, repeats=1)
    assert set(runs) == {"spawn", "pipeline"}
    assert all(len(r) == 1 and len(r[0]) == 2 and min(r[0]) > 0 for r in runs.values())
    out = capsys.readouterr().out
    assert "spawn / pipeline (all pools):" in out and out.count("first pool") == 2


def test_bench_render_times_both_renderers_on_the_same_frames(open_hand_path, capsys):
    from gears.bench.render import run_render_bench

    seconds = run_render_bench(open_hand_path, frames=2, panels=2, repeats=2)
    assert set(seconds) == {"matplotlib", "pipeline"}
    assert all(len(s) == 2 and min(s) > 0 for s in seconds.values())
    out = capsys.readouterr().out
    assert "a frame of 2 hand-and-object panels" in out and "pipeline / matplotlib:" in out


def test_bench_train_refuses_an_unknown_profile_in_one_line(open_hand_path, capsys, one_torch_thread):
    assert main(["bench", "train", "--hand", str(open_hand_path), "--profiles", "default", "huge"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["gears: error: --profiles: unknown profile 'huge' (known: default, paper)"]

