"""``make tables`` / ``gears ablations``: the paper's Table 3, every row retrained from scratch
as a DVC experiment (``dvc exp run --temp``: the workspace is left alone; stages whose inputs
the row does not change come from DVC's run cache, so e.g. the radius rows retrain only the
sphere sensor and the displacement network), then ``dvc repro tables`` puts the table into
reports/tables.md.

Each finished row leaves ``reports/ablations/<row>.json`` (:func:`model.ablations.row_record`),
keyed by its overrides and a digest of the pipeline behind this commit's full model
(:func:`pipeline_digest`: the ``evaluate`` stage's dvc.lock entry, the md5 of every input and
param up to the scores, less what only the Table 1 baselines' scores come from): a run
stopped at any point resumes with the rows not yet recorded, and an experiment that finished
but was not yet recorded is read back instead of run again.
"""

from __future__ import annotations

import hashlib
import json
import logging
import subprocess
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Callable, Sequence

from tqdm import tqdm

from model.ablations import (ROW_SETTINGS, ROWS, Ablation, full_model_digest, row_key, row_record, row_settings,
                             write_record)
from pipeline.errors import UserError

log = logging.getLogger("gears.ablations")
RECORDS = Path("reports/ablations")
Runner = Callable[[Sequence[str]], str]


class AblationError(UserError):
    """An unknown row, a repository without results to compare against, or a failed experiment."""


def run_command(cmd: Sequence[str], cwd: Path) -> str:
    """Run ``cmd`` in ``cwd``; its stdout, or AblationError with the tail of its output."""
    proc = subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise AblationError(f"{' '.join(cmd)} failed (exit {proc.returncode}): {tail[0]}")
    return proc.stdout


# rows run at once: each a `dvc exp run --temp` of its own, every training in it on one thread
# (params.yaml), so two side by side keep this machine's two cores busy (gears/repro.py)
LANES = 2
BASELINE_INPUTS = "data/baseline_fits/"
ROW_SET_PARAMS = tuple(k.split(".", 1)[1] for k, _ in ROW_SETTINGS)   # evaluate params every row sets itself


def pipeline_digest(root: Path) -> str:
    """sha256 of the ``evaluate`` stage's dvc.lock inputs (the md5 of every dep and param its
    scores came from): the pipeline every row is a change of. Left out: its outputs (a
    function of the inputs), the baselines' fits and the evaluate params each row sets itself
    (:data:`model.ablations.ROW_SETTINGS`), none of which the full model's scores depend on;
    and the rest of dvc.lock, which the report's own stages change."""
    import yaml

    path = root / "dvc.lock"
    lock = yaml.safe_load(path.read_text()) if path.is_file() else None
    entry = (lock or {}).get("stages", {}).get("evaluate")
    if entry is None:
        raise AblationError(f"{path}: no evaluate stage recorded (run `make repro` first: the rows are compared "
                            f"with its results)")
    deps = [d for d in entry.get("deps", []) if not str(d.get("path", "")).startswith(BASELINE_INPUTS)]
    params = {file: dict(section) for file, section in (entry.get("params") or {}).items()}
    for section in params.values():
        if isinstance(section.get("evaluate"), dict):
            section["evaluate"] = {k: v for k, v in section["evaluate"].items() if k not in ROW_SET_PARAMS}
    return hashlib.sha256(json.dumps({"cmd": entry.get("cmd"), "deps": deps, "params": params},
                                     sort_keys=True).encode()).hexdigest()


def param_value(value: object) -> str:
    """A value as ``dvc exp run -S`` reads it (YAML)."""
    return json.dumps(value) if not isinstance(value, str) else value


def experiment_rev(name: str, git: Callable[[Sequence[str]], str]) -> str | None:
    """The git rev of the DVC experiment called ``name``, or None."""
    for line in git(["git", "for-each-ref", "--format=%(objectname) %(refname)", "refs/exps"]).splitlines():
        rev, ref = line.split(" ", 1)
        if ref.rsplit("/", 1)[-1] == name:
            return rev
    return None


def select_rows(names: Sequence[str] | None) -> list[Ablation]:
    if not names:
        return list(ROWS)
    known = {r.name: r for r in ROWS}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise AblationError(f"unknown Table 3 row(s) {', '.join(unknown)}; the rows are {', '.join(known)}")
    return [known[n] for n in names]


def run_ablations(root: str | Path = ".", names: Sequence[str] | None = None, dvc: str = "dvc",
                  runner: Callable[[Sequence[str], Path], str] = run_command, target: str = "evaluate",
                  lanes: int = LANES) -> list[str]:
    """Run (or reuse) each selected Table 3 row in the repository ``root``, ``lanes`` rows at
    once; returns the names of the rows run now, in the rows' order. ``runner(cmd, cwd)`` runs
    a command (tests replace it; it is called from ``lanes`` threads at once)."""
    root = Path(root)
    rows = select_rows(names)
    base = pipeline_digest(root)
    segment_scores = root / "reports/segment_scores.json"
    if not segment_scores.is_file():
        raise AblationError(f"{segment_scores}: not found (run `make repro` first: the rows are compared with its "
                            f"results)")
    base_scores = full_model_digest(json.loads(segment_scores.read_text()))
    records = root / RECORDS

    def git(cmd: Sequence[str]) -> str:
        return runner(cmd, root)

    def one(row: Ablation) -> bool:
        """Record ``row``, running its experiment unless recorded or already run; True if run."""
        key = row_key(row, base)
        path = records / f"{row.name}.json"
        record = json.loads(path.read_text()) if path.is_file() else None
        if record is not None and record.get("key") == key:
            log.info("%s: recorded for this pipeline (%s), reused", row.name, path)
            if record.get("base_scores") != base_scores:   # a record from before they carried it:
                # the same key is the same pipeline, so the same full model
                write_record(path, {**record, "base_scores": base_scores})
            return False
        name = f"table3-{row.name}-{key[:8]}"
        rev = experiment_rev(name, git)
        ran = rev is None
        if ran:
            log.info("%s: dvc exp run %s (%s)", row.name, name, ", ".join(f"{k}={v}" for k, v in row.overrides))
            sets = [a for k, v in row_settings(row) for a in ("-S", f"{k}={param_value(v)}")]
            runner([dvc, "--wait-for-lock", "exp", "run", "--temp", "-n", name, *sets, target], root)
            rev = experiment_rev(name, git)
            if rev is None:
                raise AblationError(f"dvc exp run -n {name} finished but left no experiment ref")
        else:
            log.info("%s: experiment %s already ran, reading it back", row.name, name)
        eval_scores = json.loads(runner(["git", "show", f"{rev}:metrics/eval.json"], root))
        segments = json.loads(runner(["git", "show", f"{rev}:reports/segment_scores.json"], root))
        write_record(path, row_record(row, key, f"{name} ({rev[:12]})", eval_scores, segments, base_scores))
        return ran

    with ThreadPoolExecutor(max_workers=max(1, lanes)) as pool, \
            tqdm(total=len(rows), desc="Table 3 rows", unit="row") as bar:
        futures = [pool.submit(one, row) for row in rows]
        for future in as_completed(futures):
            bar.update()
        return [row.name for row, future in zip(rows, futures) if future.result()]
