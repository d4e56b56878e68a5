"""Scoring the fitted hands of a split against the ground truth (the ``evaluate`` stage).

Each segment is scored in the frames cache's canonical right-hand world: the ground truth is
the hand model with the segment's ``hand_template`` posed by the frames' MANO parameters,
the prediction is the fitted hand (:func:`model.predictions.fitted_hand`), the object is its
mesh from ``frames/objects`` (mirrored in its own frame, with the winding flipped, for a
mirrored segment) at the frames' poses. Metrics: :func:`pipeline.evaluation.metrics.evaluate_sequence`.

Aggregates are over frames (every frame of every segment counts once): MPJPE (21 joints),
MPJPE-20 (the 20 predicted joints: the wrist is an input), PD and IV are frame means; C-IoU
the mean over the frames where the ground-truth hand has a contact, the same frames for
every variant (``ciou_frames`` counts them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from model.predictions import (VARIANTS, fitted_hand, map_segment_groups, read_segment, read_variant_table,
                               segment_object_mesh, split_sequences)
from pipeline.data.feature_cache import CacheError
from pipeline.evaluation.metrics import (CIOU_FRAME_SET, IV_PITCH, ObjectGeometry, evaluate_sequence,
                                         ground_truth_contacts)
from pipeline.hand.layer import HandModel, model_with_template
from pipeline.hand.model_file import HandModelData
from pipeline.parallel import ParallelParams

METRIC_KEYS = ("mpjpe_mm", "mpjpe20_mm", "pd_mm", "iv_cm3", "ciou_pct")


def ground_truth_hand(hand_data: HandModelData, template: np.ndarray, global_orient: np.ndarray,
                      hand_pose: np.ndarray, transl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ground-truth right hand: the model with the subject's template (V*3 or (V,3))
    posed by global_orient (T,3), hand_pose (T,45), transl (T,3) -> vertices (T,V,3),
    joints (T,21,3) float64, metres."""
    model = model_with_template(hand_data, np.asarray(template, np.float64).reshape(-1, 3), side="right")
    with torch.no_grad():
        out = model(*(torch.as_tensor(x, dtype=torch.float64) for x in (global_orient, hand_pose)),
                    None, torch.as_tensor(transl, dtype=torch.float64))
    return out.vertices.numpy(), out.joints.numpy()


@dataclass(frozen=True)
class _ScoreJob:
    """What a worker needs to score a group of segments of one object (picklable)."""

    hand_data: HandModelData
    frames_dir: Path
    fits_paths: tuple[Path, ...]
    seqs: pd.DataFrame
    iv_pitch: float
    variants: tuple[str, ...]

    def __call__(self, rows: list[int]) -> list[tuple[int, list[dict]]]:
        fits = pd.concat([read_variant_table(p, "fits") for p in self.fits_paths]).set_index(["variant", "sequence"])
        hand = HandModel(self.hand_data, dtype=torch.float64)
        first = self.seqs.iloc[rows[0]]
        key = (str(first["object"]), bool(first["mirrored"]))
        obj = ObjectGeometry.from_mesh(segment_object_mesh(self.frames_dir, *key))
        out = []
        for i in rows:
            seq = self.seqs.iloc[i]
            seg = read_segment(self.frames_dir, seq)
            gt_v, gt_j = ground_truth_hand(self.hand_data, seq["hand_template"], seg.global_orient, seg.hand_pose,
                                           seg.transl)
            gt_maps = ground_truth_contacts(gt_v, self.hand_data.faces, obj, seg.scene.object_rot,
                                            seg.scene.object_transl)
            scored = []
            for variant in self.variants:
                if (variant, seg.name) not in fits.index:
                    raise CacheError(f"{', '.join(map(str, self.fits_paths))}: no {variant} fit for {seg.name} "
                                     f"(rerun fit_mano)")
                pred_v, pred_j = fitted_hand(hand, fits.loc[(variant, seg.name)])
                res = evaluate_sequence(pred_v, gt_v, pred_j, gt_j, self.hand_data.faces, obj, seg.scene.object_rot,
                                        seg.scene.object_transl, iv_pitch=self.iv_pitch,
                                        gt_contacts=gt_maps)
                scored.append({"variant": variant, "sequence": seg.name, "object": key[0], "frames": res["frames"],
                               **{k: res[k] for k in METRIC_KEYS},
                               **{f"{k}_per_frame": res[f"{k}_per_frame"] for k in METRIC_KEYS}})
            out.append((i, scored))
        return out


def score_split(hand_data: HandModelData, frames_dir: str | Path, fits_path: str | Path | list, split: str = "test",
                iv_pitch: float = IV_PITCH, variants: tuple[str, ...] = VARIANTS, workers: int = 1,
                threads: int = 1, parallel: ParallelParams = ParallelParams()) -> pd.DataFrame:
    """Per (variant, segment): object, frames and the per-frame metric arrays
    (``<metric>_per_frame``) of :func:`evaluate_sequence`, plus the segment means; rows in
    segment order. ``fits_path``: one fits file or a list of them (GEARS's and each Table 1
    method's; every variant in exactly one). ``workers`` > 1 scores the objects' segment groups in that many
    processes (``threads`` torch threads each), or on Ray (``parallel``); the rows are the same."""
    frames_dir = Path(frames_dir)
    seqs = split_sequences(frames_dir, split)
    paths = tuple(Path(p) for p in (fits_path if isinstance(fits_path, (list, tuple)) else [fits_path]))
    job = _ScoreJob(hand_data, frames_dir, paths, seqs, iv_pitch, tuple(variants))
    done = map_segment_groups(job, seqs, workers, f"evaluate {split}", threads, parallel)
    return pd.DataFrame([row for _, rows in done for row in rows])


def _plain(x: float) -> float | None:
    return None if not np.isfinite(x) else round(float(x), 4)


def pooled_metrics(rows: pd.DataFrame) -> dict:
    """Frame-pooled metrics of score rows: mean over all frames (C-IoU: over the ground-truth
    contact frames, counted in ``ciou_frames``); None where undefined (no frames, or no
    ground-truth contact anywhere)."""
    out: dict = {}
    for k in METRIC_KEYS:
        values = np.concatenate([np.asarray(v, np.float64) for v in rows[f"{k}_per_frame"]]) if len(rows) else np.zeros(0)
        values = values[np.isfinite(values)]
        out[k] = _plain(values.mean()) if len(values) else None
        if k == "ciou_pct":
            out["ciou_frames"] = int(len(values))
    return out


def segment_sums(scores: pd.DataFrame, variant: str) -> dict[str, dict[str, list[float]]]:
    """Per segment of ``variant``: {sequence: {metric: [sum, count]}} of its finite per-frame
    values -- what a pooled metric and a paired bootstrap over segments need (JSON-ready)."""
    rows = scores[scores["variant"] == variant]
    out = {}
    for _, r in rows.iterrows():
        out[str(r["sequence"])] = {}
        for k in METRIC_KEYS:
            v = np.asarray(r[f"{k}_per_frame"], np.float64)
            out[str(r["sequence"])][k] = [float(np.nansum(v)), int(np.isfinite(v).sum())]
    return out


def pooled_bootstrap(sums: np.ndarray, counts: np.ndarray, ratio: bool = False, rounds: int = 2000,
                     seed: int = 0) -> tuple[float, float, float]:
    """Pooled value (sum over count) of side 0 minus (``ratio``: over) that of side 1, with a
    95 % interval from a paired bootstrap over the N units (``rounds`` resamples with
    replacement, both sides on the same draw; seeded). sums, counts (2,N) -> (point, lo, hi)."""
    sums, counts = np.asarray(sums, np.float64), np.asarray(counts, np.float64)
    op = np.divide if ratio else np.subtract
    point = op(sums[0].sum() / counts[0].sum(), sums[1].sum() / counts[1].sum())
    draws = np.random.default_rng(seed).integers(0, sums.shape[1], (rounds, sums.shape[1]))
    boot = op(sums[0][draws].sum(1) / counts[0][draws].sum(1), sums[1][draws].sum(1) / counts[1][draws].sum(1))
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(point), float(lo), float(hi)


def paired_bootstrap(a: dict[str, dict[str, list[float]]], b: dict[str, dict[str, list[float]]],
                     rounds: int = 2000, seed: int = 0) -> dict:
    """Pooled metric of ``a`` minus that of ``b`` (each :func:`segment_sums`) over their common
    segments, with a 95 % interval from a paired bootstrap over segments (``rounds``
    resamples of the segments with replacement, both on the same draw; seeded). Returns
    {metric: {"diff", "ci95": [lo, hi]}}; None where a metric is undefined."""
    names = sorted(set(a) & set(b))
    if not names:
        return {k: None for k in METRIC_KEYS}
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(names), (rounds, len(names)))
    out = {}
    for k in METRIC_KEYS:
        sums = np.array([[side[n][k][0] for n in names] for side in (a, b)])
        counts = np.array([[side[n][k][1] for n in names] for side in (a, b)], np.float64)
        if (counts.sum(1) == 0).any():
            out[k] = None
            continue
        diff = sums[0].sum() / counts[0].sum() - sums[1].sum() / counts[1].sum()
        with np.errstate(invalid="ignore", divide="ignore"):
            boot = sums[0][draws].sum(1) / counts[0][draws].sum(1) - sums[1][draws].sum(1) / counts[1][draws].sum(1)
        lo, hi = np.nanpercentile(boot, [2.5, 97.5])
        out[k] = {"diff": _plain(diff), "ci95": [_plain(lo), _plain(hi)]}
    return out


def paired_difference(scores: pd.DataFrame, variant: str = "full", reference: str = "init_only",
                      rounds: int = 2000, seed: int = 0) -> dict:
    """Pooled metric of ``variant`` minus that of ``reference`` over the same segments of
    ``scores``, with its paired bootstrap interval (:func:`paired_bootstrap`)."""
    return paired_bootstrap(segment_sums(scores, variant), segment_sums(scores, reference), rounds, seed)


def summary(scores: pd.DataFrame) -> dict:
    """The layout of an eval JSON (one split): per variant the pooled metrics (GEARS's
    variants first, then any other, e.g. the Table 1 methods, in the order scored), then
    ``per_object`` {object: {variant: metrics}}, ``full_minus_init_only``
    (:func:`paired_difference`), ``minus_full`` {variant: that variant minus ``full``, for
    every other variant}, ``frames`` and ``sequences`` (counted once), and
    ``ciou_frames`` {"set": which frames every C-IoU is over, "count": how many}."""
    present = list(dict.fromkeys(scores["variant"]))
    variants = [v for v in VARIANTS if v in present] + [v for v in present if v not in VARIANTS]
    out: dict = {v: pooled_metrics(scores[scores["variant"] == v]) for v in variants}
    out["per_object"] = {obj: {v: pooled_metrics(g[g["variant"] == v]) for v in variants}
                         for obj, g in sorted(scores.groupby("object"), key=lambda kv: kv[0])}
    if {"full", "init_only"} <= set(variants):
        out["full_minus_init_only"] = paired_difference(scores)
    if "full" in variants and len(variants) > 1:
        out["minus_full"] = {v: paired_difference(scores, v, "full") for v in variants if v != "full"}
    first = scores[scores["variant"] == variants[0]]
    out["frames"] = int(first["frames"].sum())
    out["sequences"] = int(len(first))
    counts = {out[v]["ciou_frames"] for v in variants}
    if len(counts) != 1:
        raise ValueError(f"C-IoU over different frame counts per variant: {sorted(counts)}")
    out["ciou_frames"] = {"set": CIOU_FRAME_SET, "count": counts.pop()}
    return out
