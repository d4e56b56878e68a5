"""The README's results table is the committed metrics/eval.json, and the README stays a guide."""

from __future__ import annotations

import json
import re

from tests.import_graph import ROOT

KEYS = ("mpjpe_mm", "mpjpe20_mm", "pd_mm", "iv_cm3", "ciou_pct")
DECIMALS = {"mpjpe_mm": 2, "mpjpe20_mm": 2, "pd_mm": 2, "iv_cm3": 2, "ciou_pct": 1}


def _rows() -> dict[tuple[str, str], list[str]]:
    rows = {}
    for line in (ROOT / "README.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 + len(KEYS) and cells[0] in ("val", "test"):
            rows[(cells[0], cells[1])] = cells[2:]
    return rows


def test_the_readme_results_are_the_committed_metrics():
    scored = json.loads((ROOT / "metrics" / "eval.json").read_text())
    rows = _rows()
    assert {split for split, _ in rows} == set(scored) == {"val", "test"}
    for split, summary in scored.items():
        for variant in ("full", "init_only", "baseline"):
            assert rows[(split, variant)] == [f"{summary[variant][k]:.{DECIMALS[k]}f}" for k in KEYS], (split, variant)
        diff = summary["full_minus_init_only"]
        for cell, k in zip(rows[(split, "full − init_only")], KEYS):
            numbers = [float(x) for x in re.findall(r"[-+]?\d+\.\d+", cell)]
            assert numbers == [round(diff[k]["diff"], DECIMALS[k]), *(round(c, DECIMALS[k]) for c in diff[k]["ci95"])]


def test_the_readme_is_a_guide_under_15_kb():
    assert len((ROOT / "README.md").read_bytes()) < 15_000
