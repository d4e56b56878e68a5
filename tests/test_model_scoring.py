"""The paired bootstrap of full minus init_only in metrics/eval.json, on known score rows."""

from __future__ import annotations

import numpy as np
import pandas as pd

from model.scoring import METRIC_KEYS, paired_difference, pooled_metrics, summary


def _scores(offsets, frames=(4, 6, 5, 3, 7), seed=0) -> pd.DataFrame:
    """Score rows of init_only and full for len(frames) segments; full's per-frame values are
    init_only's plus ``offsets[segment]``; C-IoU has a NaN frame (no contact) per segment."""
    rng = np.random.default_rng(seed)
    rows = []
    for i, n in enumerate(frames):
        base = {k: rng.uniform(1.0, 20.0, n) for k in METRIC_KEYS}
        base["ciou_pct"][0] = np.nan
        for variant, shift in (("init_only", 0.0), ("full", offsets[i])):
            per = {f"{k}_per_frame": v + shift for k, v in base.items()}
            rows.append({"variant": variant, "sequence": f"s{i}", "object": "box", "frames": n, **per})
    return pd.DataFrame(rows)


def test_a_constant_difference_has_a_point_interval():
    scores = _scores([2.0] * 5)
    out = paired_difference(scores)
    for k in METRIC_KEYS:
        assert np.isclose(out[k]["diff"], 2.0) and np.allclose(out[k]["ci95"], [2.0, 2.0]), (k, out[k])


def test_the_difference_pools_frames_and_the_interval_brackets_it():
    offsets = [1.0, -1.0, 3.0, -2.0, 0.5]
    scores = _scores(offsets)
    out = paired_difference(scores, rounds=4000)
    full, init = (pooled_metrics(scores[scores["variant"] == v]) for v in ("full", "init_only"))
    for k in METRIC_KEYS:
        assert np.isclose(out[k]["diff"], full[k] - init[k], atol=1e-4)
        lo, hi = out[k]["ci95"]
        # resampled means of segment offsets stay within the offsets' range and bracket the mean
        assert min(offsets) <= lo < out[k]["diff"] < hi <= max(offsets), (k, out[k])


def test_summary_reports_it_and_is_seeded():
    scores = _scores([1.0, -1.0, 3.0, -2.0, 0.5])
    first, second = summary(scores), summary(scores)
    assert first["full_minus_init_only"] == second["full_minus_init_only"]
    assert set(first["full_minus_init_only"]) == set(METRIC_KEYS)
