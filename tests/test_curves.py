"""gears curve: the training-data subsets, the --set parsing and the curves plot."""

import json

import numpy as np
import pandas as pd
import pytest

from gears.cli import main
from gears.curves import parse_settings, plot_curves, subset_windows
from pipeline.errors import UserError


def _table():
    # object a: records r1, r2, r3 (r1 with both hands); object b: records q1, q2
    rows = [("a", "r1"), ("a", "r1"), ("a", "r2"), ("a", "r3"), ("b", "q2"), ("b", "q1")]
    seqs = pd.DataFrame(rows, columns=["object", "record"])
    windows = np.array([(i, s) for i in range(len(rows)) for s in (0, 15)], dtype=np.int64)
    return seqs, windows


def test_half_records_keeps_every_other_recording_of_each_object_with_both_hands():
    seqs, windows = _table()
    keep = subset_windows(seqs, windows, "half_records")
    # kept segments: a/r1 (both hands, 0 and 1), a/r3 (3), b/q1 (5): ranks 1 and 3 of a, 1 of b
    assert keep.tolist() == [0, 1, 2, 3, 6, 7, 10, 11]
    assert set(windows[keep, 0]) == {0, 1, 3, 5}


def test_half_objects_keeps_every_other_object_and_all_its_windows():
    seqs, windows = _table()
    keep = subset_windows(seqs, windows, "half_objects")
    assert set(windows[keep, 0]) == {0, 1, 2, 3}
    assert subset_windows(seqs, windows, "all").tolist() == list(range(len(windows)))


def test_unknown_subset_and_bad_settings_are_refused():
    seqs, windows = _table()
    with pytest.raises(UserError, match="--subset"):
        subset_windows(seqs, windows, "thirds")
    with pytest.raises(UserError, match="key=value"):
        parse_settings(["epochs"])
    assert parse_settings(["epochs=24", "lr=0.002", "profile=paper", "use_attention=false"]) == {
        "epochs": 24, "lr": 0.002, "profile": "paper", "use_attention": False}


def test_curve_command_without_caches_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["curve", "x", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "data/frames/sequences.parquet: not found" in err[0]
    assert not (tmp_path / "out").exists()


def test_plot_draws_every_result(tmp_path):
    for name, val in (("a", [0.013, 0.012]), ("b", [0.0131, 0.0125, 0.0121])):
        rec = {"name": name, "val_loss": val, "train_loss": [v + 0.001 for v in val],
               "val": {"refined_mpjpe_mm": 1000 * val[-1]}}
        (tmp_path / f"{name}.json").write_text(json.dumps(rec))
    png = plot_curves(tmp_path)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json", "curves.png"]


def test_an_earlier_result_is_kept(tmp_path):
    from gears.curves import run_curve

    (tmp_path / "e24.json").write_text("{}")
    with pytest.raises(UserError, match="e24.json: exists"):
        run_curve("e24", {}, "all", tmp_path, {})
    assert (tmp_path / "e24.json").read_text() == "{}"
