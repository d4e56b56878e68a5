"""The paper's comparison as a report: Table 1 (every method on the held-out objects) and the
ordering test (each Table 1 method minus GEARS, with its paired bootstrap interval), from the
scores of the ``evaluate`` stage (metrics/eval.json), beside the paper's numbers (GRAB test).
Pure functions of the scores' dicts; :func:`table_plot` draws them."""

from __future__ import annotations

import json
from pathlib import Path

from model.ablations import table3

METRICS = (("mpjpe_mm", "MPJPE (mm) ↓", 2, -1), ("pd_mm", "PD (mm) ↓", 2, -1), ("iv_cm3", "IV (cm³) ↓", 2, -1),
           ("ciou_pct", "C-IoU (%) ↑", 1, 1))
# (name in eval.json, label, paper's Table 1 row on GRAB test: MPJPE, PD, IV, C-IoU)
ROWS = (("full", "GEARS", (7.24, 4.36, 2.24, 22.7)), ("grip", "GRIP", (7.71, 4.80, 2.51, 19.9)),
        ("toch", "TOCH", (8.18, 5.37, 2.72, 20.1)), ("manipnet", "ManipNet", (9.32, 5.66, 3.21, 18.3)),
        ("init_only", "GEARS initializer only", (9.63, None, None, 13.2)), ("baseline", "mean pose at the wrist", None))
LABELS = {name: label for name, label, _ in ROWS}
VERDICTS = "▲ GEARS better, ▼ GEARS worse (the interval excludes 0), = the interval includes 0"


def _cell(value, decimals: int) -> str:
    return "–" if value is None else f"{value:.{decimals}f}"


def table1(split_scores: dict) -> str:
    """Markdown: one row per method present in a split's scores (``model.scoring.summary``),
    our value then the paper's (GRAB test) in each metric column."""
    head = "| method | " + " | ".join(f"{label} ours / paper" for _, label, _, _ in METRICS) + " |"
    lines = [head, "|" + "---|" * (1 + len(METRICS))]
    for name, label, paper in ROWS:
        if name not in split_scores:
            continue
        cells = [f"{_cell(split_scores[name][k], d)} / {_cell(paper[i] if paper else None, d)}"
                 for i, (k, _, d, _) in enumerate(METRICS)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ordering(split_scores: dict) -> str:
    """Markdown: for each method but GEARS, its value minus GEARS's on every metric with the
    95 % paired bootstrap interval, and a verdict per metric (:data:`VERDICTS`): GEARS better
    ▲ / worse ▼ (the interval excludes 0) or = (it includes 0)."""
    diffs = split_scores.get("minus_full", {})
    lines = ["| method − GEARS | " + " | ".join(label for _, label, _, _ in METRICS) + " |",
             "|" + "---|" * (1 + len(METRICS))]
    for name, label, _ in ROWS[1:]:
        if name not in diffs:
            continue
        cells = []
        for k, _, d, sign in METRICS:
            x = diffs[name][k]
            if x is None:
                cells.append("–")
                continue
            lo, hi = x["ci95"]
            better = lo > 0 if sign < 0 else hi < 0     # the method is worse than GEARS: GEARS better
            worse = hi < 0 if sign < 0 else lo > 0
            verdict = "▲" if better else "▼" if worse else "="
            cells.append(f"{x['diff']:+.{d}f} [{lo:+.{d}f}, {hi:+.{d}f}] {verdict}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


PAPER_TABLE2 = {"full": (7.44, 5.21), "grip": (7.92, 5.68), "manipnet": (8.22, 6.15)}   # InterCap PD mm, IV cm³


def table2(size_scores: dict) -> str:
    """Markdown Table 2 stand-in: per size group of the size benchmark (``metrics/size_benchmark.json``)
    and method, PD and IV (the paper's on InterCap beside them), MPJPE and C-IoU, and each
    method minus GEARS with its interval on PD and IV."""
    lines = ["| objects | method | PD (mm) ours / paper | IV (cm³) ours / paper | MPJPE (mm) | C-IoU (%) | "
             "PD − GEARS | IV − GEARS |", "|---|---|---|---|---|---|---|---|"]
    for group, s in size_scores.items():
        if not isinstance(s, dict) or "full" not in s or "sequences" not in s:   # groups, not the run's records
            continue
        for name in ("full", "grip", "manipnet"):
            if name not in s:
                continue
            m, paper = s[name], PAPER_TABLE2[name]
            diffs = []
            for k in ("pd_mm", "iv_cm3"):
                x = s.get("minus_full", {}).get(name, {}).get(k) if name != "full" else None
                diffs.append("–" if not x else f"{x['diff']:+.2f} [{x['ci95'][0]:+.2f}, {x['ci95'][1]:+.2f}]")
            where = f"{group} ({s['sequences']} seg, {s['frames']} fr)" if name == "full" else ""
            lines.append(f"| {where} | {LABELS[name]} | {_cell(m['pd_mm'], 2)} / {paper[0]:.2f} | "
                         f"{_cell(m['iv_cm3'], 3)} / {paper[1]:.2f} | {_cell(m['mpjpe_mm'], 2)} | "
                         f"{_cell(m['ciou_pct'], 1)} | {diffs[0]} | {diffs[1]} |")
    return "\n".join(lines)


REAL_ROWS = (("full", "GEARS"), ("init_only", "GEARS initializer only"), ("grip", "GRIP"), ("toch", "TOCH"),
             ("manipnet", "ManipNet"), ("baseline", "mean training pose at the wrist"),
             ("real_mean", "real train takes' mean joints at the wrist"), ("truth", "the repaired truth itself"))
REAL_LABELS = dict(REAL_ROWS)
JOINT_GROUPS = (("wrist", (0,)), ("finger bases", (1, 4, 7, 10, 13)), ("middle joints", (2, 5, 8, 11, 14)),
                ("distal joints", (3, 6, 9, 12, 15)), ("tips", (16, 17, 18, 19, 20)))


def _interval(x: dict | None, d: int) -> str:
    return "–" if not x or x.get("diff") is None else f"{x['diff']:+.{d}f} [{x['ci95'][0]:+.{d}f}, {x['ci95'][1]:+.{d}f}]"


def real_table(split_scores: dict) -> str:
    """Markdown: every method and reference of the real benchmark (one split of
    metrics/real_benchmark.json): the four metrics, MPJPE minus GEARS's with its interval, and
    MPJPE in the truth's contact frames and in the others."""
    lines = ["| method | " + " | ".join(label for _, label, _, _ in METRICS) + " | MPJPE − GEARS | "
             "MPJPE contact / free frames |", "|" + "---|" * (3 + len(METRICS))]
    for name, label in REAL_ROWS:
        if name not in split_scores:
            continue
        m = split_scores[name]
        diff = split_scores.get("minus_full", {}).get(name, {}).get("mpjpe_mm") if name != "full" else None
        phase = split_scores.get("where", {}).get(name, {}).get("phase_mm", {})
        lines.append(f"| {label} | " + " | ".join(_cell(m[k], d) for k, _, d, _ in METRICS) + f" | {_interval(diff, 2)} | "
                     f"{_cell(phase.get('contact'), 2)} / {_cell(phase.get('free'), 2)} |")
    return "\n".join(lines)


def real_ratios(split_scores: dict) -> str:
    """Markdown: GEARS's MPJPE over each reference's, with the paired bootstrap interval."""
    lines = ["| GEARS's MPJPE over | ratio [95 % interval] |", "|---|---|"]
    for ref, x in split_scores.get("full_over", {}).items():
        if x["ratio"] is not None:
            lines.append(f"| {REAL_LABELS.get(ref, ref)} | {x['ratio']:.3f} [{x['ci95'][0]:.3f}, {x['ci95'][1]:.3f}] |")
    return "\n".join(lines)


def real_joints(split_scores: dict) -> str:
    """Markdown: each method's mean joint error (mm) per joint group (wrist, finger bases,
    middle and distal joints, tips)."""
    where = split_scores.get("where", {})
    lines = ["| method | " + " | ".join(g for g, _ in JOINT_GROUPS) + " |", "|" + "---|" * (1 + len(JOINT_GROUPS))]
    for name, label in REAL_ROWS:
        if name in where and name != "truth":
            per = where[name]["per_joint_mm"]
            lines.append(f"| {label} | " + " | ".join(f"{sum(per[j] for j in js) / len(js):.1f}" for _, js in JOINT_GROUPS)
                         + " |")
    return "\n".join(lines)


def real_section(real_scores: dict, final_split: str = "test") -> list[str]:
    """The real-motion part of the report (metrics/real_benchmark.json): per split, the table,
    the ratios and where the error sits."""
    parts = ["## Real motion: GRAB captures of the held-out objects (the real benchmark)", "",
             "The real GRAB takes myosuite ships, retargeted to its MyoHand (`real_mocap` stage: forward kinematics, "
             "the project's hand fitted per take and contact-repaired), scored by `real_benchmark` with the networks and "
             "fit above. Every method is given the wrist, the object and the take's shape (held fixed in its MANO fit; "
             "GEARS's initializer reads it, the mean pose is built with it); the truth row is the repaired capture "
             "scored against itself (its own PD / IV; MPJPE 0 checks the scoring). Then GEARS and the mean pose once "
             "more, not given the shape. Intervals: 95 % paired bootstrap over segments.", ""]
    conversion = real_scores.get("conversion")
    if conversion:
        parts += ["The real takes as converted (`real_mocap`; frame-weighted means, mm; the residual is to the "
                  "MyoHand's captured joints, PD the deepest vertex inside the object per frame):", "",
                  "| takes | count | frames | residual: fit / repaired | PD: fit / repaired | contacts kept (%) |",
                  "|---|---|---|---|---|---|"]
        for split, c in conversion.items():
            parts.append(f"| {split} | {c['takes']} | {c['frames']} | {c['residual_fit_mm']:.2f} / "
                         f"{c['residual_repaired_mm']:.2f} | {c['pd_fit_mm']:.2f} / {c['pd_repaired_mm']:.2f} | "
                         f"{c['contacts_kept_pct']:.1f} |")
        parts.append("")
    for split in [final_split] + [s for s in ("val", "test") if s != final_split]:
        if split not in real_scores:
            continue
        plain = real_scores[split]
        s = plain.get("with_shape", plain)
        parts += [f"### Real motion ({split}: {s['sequences']} segments, {s['frames']} frames; C-IoU over "
                  f"{s['ciou_frames']['count']} contact frames)", "", real_table(s), "", real_ratios(s), "",
                  f"Mean joint error per joint group ({split}, mm):", "", real_joints(s), ""]
        if s is not plain:
            parts += [f"#### Real motion ({split}), not given the shape", "",
                      "GEARS (its initializer given no shape) and the mean pose of the zero shape, each fitted with "
                      "the shape free, as a user who does not know the subject's shape gets them.", "",
                      real_table(plain), "", real_ratios(plain), ""]
    return parts


def report(scores: dict, settings: dict[str, dict], final_split: str = "test", records: dict | None = None,
           segments: dict | None = None, size_scores: dict | None = None, base_scores: str = "",
           real_scores: dict | None = None) -> str:
    """The whole reports/tables.md: Table 1 and the ordering test on ``final_split`` (the
    paper's tables are on test) and on val (where every choice was made), Table 3 from the
    ablation ``records`` against this run's full model (``segments``: reports/segment_scores.json;
    ``base_scores``: its :func:`model.ablations.full_model_digest`),
    then the params behind each row (``settings``: method -> its params)."""
    parts = ["# The paper's comparison on the default benchmark",
             "",
             "Written by the `tables` stage from `metrics/eval.json` (`dvc repro`). The commit behind these numbers "
             "is the one whose `dvc.lock` records this file's md5 (`git log -- dvc.lock`). Ours: the default synthetic "
             "GRAB-format data, unseen objects; the paper: real GRAB test. Compare orderings, not absolute numbers. "
             "Intervals: 95 % paired bootstrap over segments (2000 resamples)."
             + (" Every method is given each segment's true shape (GEARS's initializer reads it, every MANO fit "
                "holds it, the mean pose is built with it)." if any(isinstance(s, dict) and s.get("given_shape")
                                                                    for s in scores.values()) else ""), ""]
    for split in [final_split] + [s for s in sorted(scores) if s != final_split]:
        if split not in scores:
            continue
        s = scores[split]
        parts += [f"## Table 1 ({split}: {s['sequences']} segments, {s['frames']} frames; C-IoU over "
                  f"{s['ciou_frames']['count']} contact frames)", "", table1(s), "",
                  f"### Ordering test ({split}): each method minus GEARS", "", ordering(s), "", VERDICTS, ""]
    if size_scores:
        parts += ["## Table 2 stand-in: larger objects (the size benchmark)", "",
                  "The test objects scaled ×1.5 and ×2 and large objects of 30–60 cm, one synthetic take each by the "
                  "dataset's generator (`size_benchmark` stage). The paper's Table 2 is InterCap's larger objects, "
                  "whose numbers stand beside ours; few segments per group, so read the intervals.", "",
                  table2(size_scores), ""]
    if real_scores and any(split in real_scores for split in ("val", "test")):
        parts += real_section(real_scores, final_split)
    parts += ["## Table 3: ablations (`make tables`)", ""]
    if not records:
        parts += ["Not run yet: `make tables` retrains every row (about 2 hours on 2 cores) and records it in "
                  "`reports/ablations/`.", ""]
    elif segments is None:
        parts += ["reports/segment_scores.json is missing (run the evaluate stage).", ""]
    else:
        for split in [final_split] + [s for s in sorted(scores) if s != final_split]:
            if split in scores and split in segments:
                parts += [f"### Table 3 ({split})", "", table3(records, scores, segments, split, base_scores), ""]
        parts += ["Rows: " + "; ".join(f"{r['label']}: experiment {r['experiment']}" for r in records.values()), ""]
    parts += ["## Params behind each row", ""]
    for name, values in settings.items():
        shown = json.dumps(values, sort_keys=True, default=str)
        parts.append(f"- **{LABELS.get(name, name)}**: `{shown}`")
    return "\n".join(parts) + "\n"


def table_plot(split_scores: dict, out: str | Path, title: str) -> None:
    """A PNG: one panel per metric, a bar per method with the 95 % interval of its difference
    to GEARS drawn around its value (GEARS's bar has none)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n, _, _ in ROWS if n in split_scores]
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.6))
    for ax, (k, label, _, _) in zip(axes, METRICS):
        values = [split_scores[n][k] or 0.0 for n in names]
        lo, hi = [], []
        for n, v in zip(names, values):
            x = split_scores.get("minus_full", {}).get(n, {}) if n != "full" else None
            if x and x.get(k):
                base = split_scores["full"][k]
                lo.append(v - (base + x[k]["ci95"][0]))
                hi.append(base + x[k]["ci95"][1] - v)
            else:
                lo.append(0.0)
                hi.append(0.0)
        colours = ["tab:orange" if n == "full" else "tab:grey" if n in ("init_only", "baseline") else "tab:blue"
                   for n in names]
        ax.bar(range(len(names)), values, yerr=[lo, hi], color=colours, capsize=3)
        ax.set_xticks(range(len(names)), [LABELS[n].replace(" ", "\n", 2) for n in names], fontsize=7)
        ax.set_title(label)
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)
