"""The paper's Table 3 as data: each ablation row's params overrides (applied to params.yaml
by ``make tables``, each row retrained from scratch with the same seeds as a DVC experiment),
the record a finished row leaves, and the table assembled from the records with each row's
paired bootstrap interval against the full model of the same commit."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from model.scoring import paired_bootstrap
from pipeline.atomic import atomic_write_text


@dataclass(frozen=True)
class Ablation:
    """One row: ``name`` (file and experiment name), ``label``, ``overrides`` {dotted param:
    value}, ``paper`` (MPJPE mm, C-IoU %) of the paper's Table 3 on GRAB test, or None."""

    name: str
    label: str
    overrides: tuple[tuple[str, object], ...]
    paper: tuple[float, float] | None


ROWS = (
    Ablation("r0", "r = 0 (no joint-local features)", (("sensor.sphere.radius", 0.0),), (9.34, 14.8)),
    Ablation("r1", "r = 1 cm", (("sensor.sphere.radius", 0.01),), None),
    Ablation("r2", "r = 2 cm", (("sensor.sphere.radius", 0.02),), (7.28, 22.1)),
    Ablation("r3", "r = 3 cm", (("sensor.sphere.radius", 0.03),), (7.24, 21.9)),
    Ablation("no_displacement", "w/o displacement", (("train_disp.enabled", False),), (9.63, 13.2)),
    Ablation("no_attention", "w/o attention", (("train_disp.use_attention", False),), (7.85, 18.4)),
    Ablation("no_synthetic", "w/o synthetic sequences",
             (("train_init.use_synthetic", False), ("train_disp.use_synthetic", False)), (7.31, 20.6)),
    Ablation("iterative", "iterative refinement (1 pass)", (("predict.refine_iterations", 1),), (7.37, 19.2)),
)
FULL_PAPER = (7.24, 22.7)
# Set in every row's experiment besides its own overrides: a row needs only GEARS's ``full``
# scores, so its evaluate scores no Table 1 method (the scores of the variants it does score
# are the same: each variant is scored on its own). Its experiment runs up to evaluate, so
# the render stage's pictures are not drawn.
ROW_SETTINGS = (("evaluate.methods", []),)
TABLE_METRICS = ("mpjpe_mm", "pd_mm", "iv_cm3", "ciou_pct")


def row_settings(row: Ablation) -> tuple[tuple[str, object], ...]:
    """Every param a row's experiment sets: its overrides, then :data:`ROW_SETTINGS`."""
    return row.overrides + ROW_SETTINGS


def row_key(row: Ablation, base: str) -> str:
    """What a finished row's record must match to be reused: the params its experiment sets
    (:func:`row_settings`) and ``base`` (a digest of the pipeline behind the full model), as a
    short sha256."""
    return hashlib.sha256(json.dumps([row_settings(row), base], sort_keys=True, default=str).encode()).hexdigest()[:16]


def full_model_digest(segment_scores: dict) -> str:
    """sha256 of the full model's per-segment sums in reports/segment_scores.json (split ->
    variant -> segment -> sums): the scores a row's interval is taken against. The Table 1
    methods' scores are not part of it, so a change of a baseline leaves the rows current."""
    full = {split: v["full"] for split, v in segment_scores.items() if "full" in v}
    return hashlib.sha256(json.dumps(full, sort_keys=True).encode()).hexdigest()


def row_record(row: Ablation, key: str, experiment: str, eval_scores: dict, segment_scores: dict,
               base_scores: str) -> dict:
    """The record ``make tables`` writes for a finished row: its identity, the experiment (DVC
    name and git rev), ``base_scores`` (:func:`full_model_digest` of the full model it is a
    change of), the ``full`` variant's pooled metrics per split and its
    per-segment sums (for the interval against the full model)."""
    return {"name": row.name, "label": row.label, "overrides": dict(row.overrides), "key": key,
            "experiment": experiment, "base_scores": base_scores,
            "metrics": {s: {k: v["full"][k] for k in TABLE_METRICS} for s, v in eval_scores.items()},
            "segments": {s: v["full"] for s, v in segment_scores.items()}}


def write_record(path: str | Path, record: dict) -> None:
    """Write one row's record (atomically; the layout :func:`read_records` reads)."""
    atomic_write_text(Path(path), json.dumps(record, sort_keys=True, indent=1) + "\n")


def read_records(folder: str | Path) -> dict[str, dict]:
    """The rows' records in ``folder`` (``<name>.json``), by name."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(Path(folder).glob("*.json"))}


def is_stale(record: dict, base_scores: str) -> bool:
    """Whether ``record`` was made against another full model than the one whose
    :func:`full_model_digest` is ``base_scores`` (or before records carried one)."""
    return record.get("base_scores") != base_scores


def table3(records: dict[str, dict], full_scores: dict, full_segments: dict, split: str, base_scores: str) -> str:
    """Markdown Table 3 on ``split``: the full model (this commit's metrics/eval.json and
    reports/segment_scores.json, whose :func:`full_model_digest` is ``base_scores``) and every
    recorded row, ours / paper for MPJPE and C-IoU, PD and IV ours, and each row minus full
    with its 95 % paired bootstrap interval. A row recorded against another full model is
    shown as stale, without numbers: its interval against this one would mean nothing."""
    head = ("| row | MPJPE (mm) ours / paper | C-IoU (%) ours / paper | PD (mm) | IV (cm³) | "
            "MPJPE − full [95 %] | C-IoU − full [95 %] |")
    lines = [head, "|---|---|---|---|---|---|---|"]
    full = full_scores[split]["full"]
    lines.append(f"| full (r = 2.5 cm) | {full['mpjpe_mm']:.2f} / {FULL_PAPER[0]:.2f} | {full['ciou_pct']:.1f} / "
                 f"{FULL_PAPER[1]:.1f} | {full['pd_mm']:.2f} | {full['iv_cm3']:.2f} | – | – |")
    for row in ROWS:
        rec = records.get(row.name)
        if rec is None or split not in rec["metrics"]:
            lines.append(f"| {row.label} | not run | | | | | |")
            continue
        if is_stale(rec, base_scores):
            lines.append(f"| {row.label} | stale: recorded against another full model (`make tables` re-runs it) "
                         f"| | | | | |")
            continue
        m = rec["metrics"][split]
        d = paired_bootstrap(rec["segments"][split], full_segments[split]["full"])
        paper = row.paper or (None, None)

        def both(value, ref, dec):
            return f"{value:.{dec}f} / {'–' if ref is None else f'{ref:.{dec}f}'}"

        def diff(k, dec):
            x = d[k]
            return "–" if x is None else f"{x['diff']:+.{dec}f} [{x['ci95'][0]:+.{dec}f}, {x['ci95'][1]:+.{dec}f}]"

        lines.append(f"| {row.label} | {both(m['mpjpe_mm'], paper[0], 2)} | {both(m['ciou_pct'], paper[1], 1)} | "
                     f"{m['pd_mm']:.2f} | {m['iv_cm3']:.2f} | {diff('mpjpe_mm', 2)} | {diff('ciou_pct', 1)} |")
    return "\n".join(lines)
