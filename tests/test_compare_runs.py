"""gears.compare_runs: the pooled, paired take bootstrap on known answers, and a bad workspace."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gears.compare_runs import main, paired_pooled, pooled


def _scores(means, frames, variant="full"):
    return pd.DataFrame({"variant": variant, "sequence": [f"s{i}" for i in range(len(means))],
                         "mpjpe_mm": means, "frames": frames})


def test_pooled_weights_each_take_by_its_frames():
    sums, frames = pooled(_scores([10.0, 20.0], [30, 10]), "full")
    assert sums.sum() / frames.sum() == pytest.approx((10 * 30 + 20 * 10) / 40)


def test_paired_pooled_on_known_answers():
    base = pooled(_scores([10.0, 20.0, 14.0, 8.0], [30, 10, 50, 20]), "full")
    same = paired_pooled(base, base, ratio=False)
    assert same == (0.0, 0.0, 0.0)
    half = pooled(_scores([5.0, 10.0, 7.0, 4.0], [30, 10, 50, 20]), "full")
    assert paired_pooled(half, base, ratio=True) == pytest.approx((0.5, 0.5, 0.5))
    shifted = pooled(_scores([11.0, 21.0, 15.0, 9.0], [30, 10, 50, 20]), "full")
    assert paired_pooled(shifted, base, ratio=False) == pytest.approx((1.0, 1.0, 1.0))
    # a take only one side has is left out; no common take is refused
    extra = pooled(_scores([10.0, 20.0, 14.0, 8.0, 99.0], [30, 10, 50, 20, 40]), "full")
    assert paired_pooled(extra, base, ratio=False) == (0.0, 0.0, 0.0)
    other = pooled(_scores([1.0], [5]).assign(sequence=["x"]), "full")
    with pytest.raises(ValueError, match="no take in common"):
        paired_pooled(other, base, ratio=True)
    # differences that vary by take give an interval around the pooled difference
    varied = pooled(_scores([12.0, 18.0, 15.0, 8.5], [30, 10, 50, 20]), "full")
    p, lo, hi = paired_pooled(varied, base, ratio=False)
    exact = (12 * 30 + 18 * 10 + 15 * 50 + 8.5 * 20 - (10 * 30 + 20 * 10 + 14 * 50 + 8 * 20)) / 110
    assert p == pytest.approx(exact) and lo < p < hi


def test_a_folder_that_is_not_a_workspace_is_one_line_and_exit_2(tmp_path, capsys):
    assert main([str(tmp_path), str(tmp_path)]) == 2
    out = capsys.readouterr().err.strip().splitlines()
    assert len(out) == 1 and str(tmp_path) in out[0] and "no metrics/eval.json" in out[0]
