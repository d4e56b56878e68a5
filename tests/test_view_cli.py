"""`gears view` refuses what it cannot show with one line and exit status 2, before any server starts."""

from __future__ import annotations

import pandas as pd
import pytest

from gears.cli import main


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gears: error: "), err
    return err


def _frames_cache(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    pd.DataFrame({"sequence": ["s1/mug_lift_1/right/0"], "object": ["mug"], "record": ["s1/mug_lift_1"],
                  "side": ["right"], "frames": [40], "split": ["test"]}).to_parquet(frames / "sequences.parquet")
    return frames


def test_a_folder_without_hands_npz(tmp_path, capsys):
    err = _one_line_error(capsys, ["view", str(tmp_path)])
    assert f"{tmp_path / 'hands.npz'}: not found" in err


def test_an_unknown_split(tmp_path, capsys):
    frames = _frames_cache(tmp_path)
    err = _one_line_error(capsys, ["view", "--split", "nosuch", "--frames-dir", str(frames)])
    assert "split 'nosuch' has no segments" in err


def test_a_split_without_its_fits(tmp_path, capsys):
    frames = _frames_cache(tmp_path)
    err = _one_line_error(capsys, ["view", "--split", "test", "--frames-dir", str(frames),
                                   "--fits-dir", str(tmp_path / "fits")])
    assert f"{tmp_path / 'fits' / 'test.parquet'}: not found" in err


def test_a_missing_frames_cache(tmp_path, capsys):
    err = _one_line_error(capsys, ["view", "--split", "test", "--frames-dir", str(tmp_path / "none")])
    assert "sequences.parquet" in err


@pytest.mark.parametrize("argv", [["view"], ["view", "out", "--split", "test"]])
def test_a_prediction_or_a_split(argv, capsys):
    assert "not both" in _one_line_error(capsys, argv)


def test_it_prints_the_url_and_ctrl_c_stops_it_cleanly(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from tests.test_view_browser import _free_port, _prediction_dir

    out = _prediction_dir(tmp_path / "out")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "gears.cli", "view", str(out), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if line.startswith("gears view: open") or not line:
                break
        assert f"http://127.0.0.1:{port}" in lines[-1], lines
        proc.send_signal(signal.SIGINT)
        time.sleep(0.05)
        proc.send_signal(signal.SIGINT)            # an impatient second Ctrl-C during the shutdown
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err, err
