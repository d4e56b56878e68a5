"""Two workspaces of the pipeline side by side, one split: ``python -m gears.compare_runs BASE
OTHER [val|test]``.

Prints, per method, the synthetic MPJPE (``metrics/eval.json``) of BASE and OTHER with OTHER
minus BASE and its 95 % interval (:func:`model.scoring.paired_bootstrap` over the segments of
``reports/segment_scores.json``), then the same for the real benchmark without and with the
take's shape (``data/real_benchmark/<split>/{fits,fits_with_shape}/scores.parquet``: the pooled,
frame-weighted MPJPE, paired bootstrap over takes) and, per workspace, GEARS over each reference.
What a docs/experiments.md entry quotes when one param changed between two runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from model.scoring import paired_bootstrap, pooled_bootstrap
from pipeline.errors import exit_process

SYNTHETIC = ("full", "init_only", "baseline", "toch", "manipnet", "grip")
REAL = ("full", "init_only", "baseline", "real_mean", "toch", "manipnet", "grip")
REFERENCES = ("baseline", "real_mean", "init_only")


def pooled(scores: pd.DataFrame, variant: str) -> tuple[pd.Series, pd.Series]:
    """Per take of ``variant`` in a real benchmark scores table: (MPJPE sum = mean x frames,
    frames), indexed by sequence, sorted."""
    rows = scores[scores["variant"] == variant].set_index("sequence").sort_index()
    return rows["mpjpe_mm"] * rows["frames"], rows["frames"].astype(np.float64)


def paired_pooled(a: tuple[pd.Series, pd.Series], b: tuple[pd.Series, pd.Series], ratio: bool,
                  rounds: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """Pooled MPJPE of ``a`` minus (``ratio``: over) that of ``b`` on their common takes, with a
    95 % interval from a paired bootstrap over takes: (point, lo, hi)."""
    names = a[0].index.intersection(b[0].index)
    if not len(names):
        raise ValueError("no take in common")
    sums = np.stack([a[0].loc[names].to_numpy(np.float64), b[0].loc[names].to_numpy(np.float64)])
    counts = np.stack([a[1].loc[names].to_numpy(np.float64), b[1].loc[names].to_numpy(np.float64)])
    return pooled_bootstrap(sums, counts, ratio=ratio, rounds=rounds, seed=seed)


def report(base: Path, other: Path, split: str) -> list[str]:
    """The printed lines (module docstring)."""
    lines = [f"synthetic {split}: MPJPE mm {base} -> {other}, difference [95 %]"]
    seg = [json.loads((w / "reports/segment_scores.json").read_text())[split] for w in (base, other)]
    ev = [json.loads((w / "metrics/eval.json").read_text())[split] for w in (base, other)]
    for v in SYNTHETIC:
        d = paired_bootstrap(seg[1][v], seg[0][v])["mpjpe_mm"]
        lines.append(f"  {v:10s} {ev[0][v]['mpjpe_mm']:7.2f} -> {ev[1][v]['mpjpe_mm']:7.2f}   "
                     f"{d['diff']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}]")
    for part in ("fits", "fits_with_shape"):
        paths = [w / "data/real_benchmark" / split / part / "scores.parquet" for w in (base, other)]
        if not all(p.is_file() for p in paths):
            lines.append(f"real {split} ({part}): not in both workspaces")
            continue
        sc = [pd.read_parquet(p) for p in paths]
        lines.append(f"real {split} ({part}): MPJPE mm, difference [95 %]")
        for v in REAL:
            if not all((s["variant"] == v).any() for s in sc):
                continue
            a, b = pooled(sc[1], v), pooled(sc[0], v)
            p, lo, hi = paired_pooled(a, b, ratio=False)
            lines.append(f"  {v:10s} {b[0].sum() / b[1].sum():7.2f} -> {a[0].sum() / a[1].sum():7.2f}   "
                         f"{p:+.2f} [{lo:+.2f}, {hi:+.2f}]")
        for name, s in zip((base, other), sc):
            parts = [f"/{ref} {r:.3f} [{lo:.3f}, {hi:.3f}]" for ref in REFERENCES if (s["variant"] == ref).any()
                     for r, lo, hi in [paired_pooled(pooled(s, "full"), pooled(s, ref), ratio=True)]]
            lines.append(f"  GEARS in {name}: " + "  ".join(parts))
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gears.compare_runs", description=__doc__.split("\n\n")[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("other", type=Path)
    ap.add_argument("split", nargs="?", default="val", choices=("val", "test"))
    args = ap.parse_args(argv)
    for w in (args.base, args.other):
        if not (w / "metrics/eval.json").is_file():
            print(f"gears.compare_runs: error: {w}: no metrics/eval.json (not a workspace that ran the pipeline)",
                  file=sys.stderr)
            return 2
    print("\n".join(report(args.base, args.other, args.split)))
    return 0


if __name__ == "__main__":
    exit_process(main())
