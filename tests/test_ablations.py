"""Table 3's machinery: the paired interval from per-segment sums, the rows' records, the
resumable runner (with its commands recorded instead of run; the real `dvc exp run` is in
tests/test_dvc_pipeline.py) and the tables report."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

from gears.ablations import AblationError, pipeline_digest, run_ablations
from model.ablations import ROWS, full_model_digest, read_records, row_key, table3
from model.report_tables import ordering, report, table1, table_plot
from model.scoring import METRIC_KEYS, paired_bootstrap


def _sums(values_per_segment: dict[str, np.ndarray]) -> dict:
    return {name: {k: [float(v.sum()), int(len(v))] for k in METRIC_KEYS} for name, v in values_per_segment.items()}


def test_paired_bootstrap_of_a_constant_shift_is_that_shift_with_a_zero_width_interval():
    rng = np.random.default_rng(0)
    base = {f"s{i}": rng.normal(10, 2, size=rng.integers(5, 40)) for i in range(12)}
    shifted = {n: v + 1.5 for n, v in base.items()}
    d = paired_bootstrap(_sums(shifted), _sums(base))
    for k in METRIC_KEYS:
        assert d[k]["diff"] == pytest.approx(1.5)
        assert d[k]["ci95"] == pytest.approx([1.5, 1.5])


def test_paired_bootstrap_pools_frames_and_its_interval_covers_the_difference():
    rng = np.random.default_rng(1)
    a = {f"s{i}": rng.normal(10 + i, 1, size=10 * (i + 1)) for i in range(8)}
    b = {f"s{i}": rng.normal(10, 1, size=10) for i in range(8)}
    d = paired_bootstrap(_sums(a), _sums(b))["mpjpe_mm"]
    pooled = np.concatenate(list(a.values())).mean() - np.concatenate(list(b.values())).mean()
    assert d["diff"] == pytest.approx(pooled, abs=1e-4)   # reported to 4 decimals
    assert d["ci95"][0] < pooled < d["ci95"][1]


def _scores(full: float, others: dict[str, float]) -> dict:
    def metrics(x):
        return {"mpjpe_mm": x, "mpjpe20_mm": x, "pd_mm": x / 10, "iv_cm3": x / 100, "ciou_pct": 30 - x}
    out = {"full": metrics(full), **{k: metrics(v) for k, v in others.items()}, "sequences": 3, "frames": 90,
           "ciou_frames": {"set": "gt contact", "count": 50}}
    out["minus_full"] = {k: {m: {"diff": metrics(v)[m] - metrics(full)[m],
                                 "ci95": [metrics(v)[m] - metrics(full)[m] - 0.01, metrics(v)[m] - metrics(full)[m] + 0.01]}
                             for m in METRIC_KEYS} for k, v in others.items()}
    return out


def test_the_ordering_test_names_the_winner_only_where_the_interval_excludes_zero():
    s = _scores(10.0, {"grip": 12.0, "toch": 8.0})
    s["minus_full"]["manipnet"] = {m: {"diff": 0.1, "ci95": [-0.2, 0.4]} for m in METRIC_KEYS}
    s["manipnet"] = s["full"]
    rows = {line.split("|")[1].strip(): line for line in ordering(s).splitlines()[2:]}
    # GRIP's error is higher (MPJPE, PD, IV) and its C-IoU lower: GEARS better on all four
    assert rows["GRIP"].count("▲") == 4
    assert rows["TOCH"].count("▼") == 4
    assert rows["ManipNet"].count("=") == 4
    t1 = table1(s)
    assert "| GEARS | 10.00 / 7.24 |" in t1 and "| GRIP | 12.00 / 7.71 |" in t1


def test_table_plot_writes_a_png(tmp_path):
    table_plot(_scores(10.0, {"grip": 12.0, "toch": 8.0, "baseline": 20.0}), tmp_path / "t.png", "t")
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG" and not list(tmp_path.glob("*.tmp*"))


def _lock(root: Path, fits_md5: str = "1", baseline_md5: str = "7", methods: tuple = ("toch",)) -> None:
    entry = {"cmd": "python -m stages.evaluate",
             "deps": [{"path": "data/fits", "md5": fits_md5}, {"path": "data/baseline_fits/toch", "md5": baseline_md5}],
             "params": {"params.yaml": {"evaluate": {"iv_pitch": 0.005, "methods": list(methods)}}},
             "outs": [{"path": "metrics/eval.json", "md5": baseline_md5 + fits_md5}]}
    (root / "dvc.lock").write_text(yaml.safe_dump({"schema": "2.0", "stages": {"evaluate": entry}}))


def _repo(tmp_path: Path, segments: dict | None = None) -> Path:
    """A repository with an evaluate stage in dvc.lock and the full model's segment sums."""
    _lock(tmp_path)
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports/segment_scores.json").write_text(json.dumps({s: {"full": v} for s, v in
                                                                     (segments or {"val": {}}).items()}))
    return tmp_path


class FakeDvc:
    """Records the commands; `dvc exp run -n NAME` makes an experiment whose full model is
    ``shift`` mm worse than the base on every segment."""

    def __init__(self, base_segments: dict, shift: float = 1.0):
        self.commands, self.refs, self.base, self.shift = [], {}, base_segments, shift
        self.lock = threading.Lock()

    def __call__(self, cmd, cwd):
        if cmd[:2] == ["dvc", "--wait-for-lock"]:   # rows run side by side wait for DVC's lock
            cmd = ["dvc", *cmd[2:]]
        with self.lock:
            return self.answer(cmd)

    def answer(self, cmd):
        self.commands.append(list(cmd))
        if cmd[:3] == ["dvc", "exp", "run"]:
            name = cmd[cmd.index("-n") + 1]
            self.refs[name] = f"{len(self.refs):040x}"
            return ""
        if cmd[:2] == ["git", "for-each-ref"]:
            return "".join(f"{rev} refs/exps/ab/cd/{name}\n" for name, rev in self.refs.items())
        if cmd[:2] == ["git", "show"]:
            path = cmd[2].split(":", 1)[1]
            seg = {s: {n: {k: [v[0] + self.shift * v[1], v[1]] for k, v in m.items()} for n, m in full.items()}
                   for s, full in self.base.items()}
            if path == "reports/segment_scores.json":
                return json.dumps({s: {"full": v} for s, v in seg.items()})
            return json.dumps({s: {"full": {k: 11.0 for k in METRIC_KEYS}} for s in self.base})
        raise AssertionError(cmd)


def test_make_tables_runs_each_row_once_resumes_and_reruns_after_a_pipeline_change(tmp_path):
    base = {"val": _sums({"a": np.full(10, 10.0), "b": np.full(5, 12.0)})}
    root = _repo(tmp_path, base)
    dvc = FakeDvc(base)
    assert run_ablations(root, ["r0", "no_attention"], runner=dvc) == ["r0", "no_attention"]
    runs = {c[c.index("-n") + 1].split("-")[1]: c for c in dvc.commands if c[:3] == ["dvc", "exp", "run"]}
    assert runs["r0"][3:] == ["--temp", "-n", f"table3-r0-{row_key(ROWS[0], pipeline_digest(root))[:8]}",
                              "-S", "sensor.sphere.radius=0.0", "-S", "evaluate.methods=[]", "evaluate"]
    assert runs["no_attention"][6:8] == ["-S", "train_disp.use_attention=false"] and len(runs) == 2
    records = read_records(root / "reports/ablations")
    assert set(records) == {"r0", "no_attention"}
    # a second run reuses the records: no experiment
    dvc.commands.clear()
    assert run_ablations(root, ["r0", "no_attention"], runner=dvc) == []
    assert not [c for c in dvc.commands if c[:2] == ["dvc", "exp"]]
    # an experiment that finished but whose record was lost is read back, not run again
    (root / "reports/ablations/r0.json").unlink()
    assert run_ablations(root, ["r0"], runner=dvc) == [] and (root / "reports/ablations/r0.json").is_file()
    # a baseline changed, or the Table 1 methods: the rows stay current
    _lock(root, baseline_md5="8", methods=())
    assert run_ablations(root, ["r0", "no_attention"], runner=dvc) == []
    # another upstream pipeline (and so another full model): the rows run again
    _lock(root, fits_md5="2")
    base = {"val": _sums({"a": np.full(10, 10.0), "b": np.full(5, 13.0)})}
    (root / "reports/segment_scores.json").write_text(json.dumps({"val": {"full": base["val"]}}))
    dvc.base = base
    assert run_ablations(root, ["r0"], runner=dvc) == ["r0"]
    # the table: each row 1 mm worse than full on every frame -> +1.00 [+1.00, +1.00]; the row
    # not re-run since the change is shown stale, without numbers
    full_scores = {"val": {"full": {k: 11.0 for k in METRIC_KEYS}}}
    records = read_records(root / "reports/ablations")
    now = full_model_digest({"val": {"full": base["val"]}})
    assert records["r0"]["base_scores"] == now != records["no_attention"]["base_scores"]
    text = table3(records, full_scores, {"val": {"full": base["val"]}}, "val", now)
    r0 = next(line for line in text.splitlines() if line.startswith("| r = 0"))
    assert "+1.00 [+1.00, +1.00]" in r0 and "| 11.00 / 9.34 |" in r0
    assert "| w/o attention | stale: recorded against another full model" in text
    assert "| r = 1 cm | not run |" in text


def test_make_tables_runs_two_rows_at_once_each_waiting_for_dvc_s_lock(tmp_path):
    dvc = FakeDvc({"val": _sums({"a": np.full(10, 10.0)})})
    both_started = threading.Barrier(2, timeout=30)
    raw, running, most = [], [0], [0]

    def runner(cmd, cwd, pair: bool):
        if "exp" in cmd and "run" in cmd:
            with dvc.lock:
                raw.append(list(cmd))
                running[0] += 1
                most[0] = max(most[0], running[0])
            if pair:
                both_started.wait()   # broken (the run fails) unless a second row's experiment starts meanwhile
            with dvc.lock:
                running[0] -= 1
        return dvc(cmd, cwd)

    root = _repo(tmp_path, dvc.base)
    assert run_ablations(root, ["r0", "r1", "r2", "r3"], runner=lambda c, w: runner(c, w, True),
                         lanes=2) == ["r0", "r1", "r2", "r3"]
    assert len(raw) == 4 and all(c[:4] == ["dvc", "--wait-for-lock", "exp", "run"] for c in raw) and most[0] == 2
    assert set(read_records(root / "reports/ablations")) == {"r0", "r1", "r2", "r3"}
    (tmp_path / "one").mkdir()
    most[0] = 0
    assert run_ablations(_repo(tmp_path / "one", dvc.base), ["no_attention", "no_synthetic"],
                         runner=lambda c, w: runner(c, w, False), lanes=1) == ["no_attention", "no_synthetic"]
    assert most[0] == 1


def test_a_record_made_before_records_named_their_full_model_gets_its_digest_when_reused(tmp_path):
    dvc = FakeDvc({"val": _sums({"a": np.full(10, 10.0)})})
    root = _repo(tmp_path, dvc.base)
    run_ablations(root, ["r0"], runner=dvc)
    path = root / "reports/ablations/r0.json"
    old = {k: v for k, v in json.loads(path.read_text()).items() if k != "base_scores"}
    path.write_text(json.dumps(old))
    full = {"val": {"full": {k: 10.0 for k in METRIC_KEYS}}}
    segments = {"val": {"full": dvc.base["val"]}}
    assert "stale" in table3(read_records(path.parent), full, segments, "val", full_model_digest(segments))
    dvc.commands.clear()
    assert run_ablations(root, ["r0"], runner=dvc) == [] and not [c for c in dvc.commands if c[:2] == ["dvc", "exp"]]
    assert json.loads(path.read_text()) == {**old, "base_scores": full_model_digest(segments)}
    assert "stale" not in table3(read_records(path.parent), full, segments, "val", full_model_digest(segments))


def test_make_tables_refuses_unknown_rows_and_a_repository_without_results(tmp_path):
    with pytest.raises(AblationError, match="unknown Table 3 row"):
        run_ablations(_repo(tmp_path), ["r9"], runner=FakeDvc({}))
    with pytest.raises(AblationError, match="no evaluate stage recorded"):
        run_ablations(tmp_path / "empty", None, runner=FakeDvc({}))
    (tmp_path / "reports/segment_scores.json").unlink()
    with pytest.raises(AblationError, match="segment_scores.json: not found"):
        run_ablations(tmp_path, None, runner=FakeDvc({}))


def test_table2_has_a_row_per_group_and_method_and_skips_the_runs_records():
    size = {"x1p5": _scores(10.0, {"grip": 12.0, "manipnet": 8.0}), "fit_error_mm": {"full": 1.0, "grip": 2.0},
            "takes": 1}
    from model.report_tables import table2
    rows = table2(size).splitlines()[2:]
    assert len(rows) == 3 and rows[0].startswith("| x1p5 (3 seg, 90 fr) | GEARS | 1.00 / 7.44 |")
    assert "| GRIP | 1.20 / 7.92 |" in rows[1] and "+0.20 [+0.19, +0.21]" in rows[1]


def test_the_report_says_when_table3_was_not_run():
    s = {"test": _scores(10.0, {"grip": 12.0}), "val": _scores(9.0, {"grip": 11.0})}
    text = report(s, {"full": {"epochs": 8}}, records={}, segments=None)
    assert text.index("## Table 1 (test") < text.index("## Table 1 (val")
    assert "Not run yet: `make tables`" in text and '**GEARS**: `{"epochs": 8}`' in text


def test_the_full_model_digest_reads_only_the_full_model_s_segments():
    full = _sums({"a": np.full(4, 10.0)})
    other = _sums({"a": np.full(4, 12.0)})
    digest = full_model_digest({"val": {"full": full}})
    assert full_model_digest({"val": {"full": full, "toch": other, "init_only": other}}) == digest
    assert full_model_digest({"val": {"full": other}}) != digest
    assert full_model_digest({"val": {"full": full}, "test": {"full": full}}) != digest
