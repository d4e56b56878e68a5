"""`gears repro` (`make repro`): the pipeline cut into jobs that run side by side as soon as what
they read is done, checked on toy graphs with known answers, on this repository's dvc.yaml, with
stand-in processes that log when they run, and end to end on a tiny DVC project whose two arms
can only finish if they run at once."""

from __future__ import annotations

import io
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gears.repro import ReproError, _echo, plan_repro, run_repro, stage_graph

ROOT = Path(__file__).resolve().parents[1]


def test_a_job_is_what_its_last_stages_need_that_no_earlier_job_holds():
    deps = {"a": set(), "b1": {"a"}, "c1": {"b1"}, "b2": {"a"}, "c2": {"b2", "a"}, "d": {"c1", "c2"}}
    plan = plan_repro(deps, (("src", ("a",)), ("x", ("c1",)), ("y", ("c2",))))
    assert plan == [("src", ["a"], set()), ("x", ["b1", "c1"], {"src"}), ("y", ["b2", "c2"], {"src"}),
                    ("rest", ["d"], {"x", "y"})]
    # without a job of its own, the shared source goes to the first job that needs it
    plan = plan_repro(deps, (("x", ("c1",)), ("y", ("c2",))))
    assert plan[:2] == [("x", ["a", "b1", "c1"], set()), ("y", ["b2", "c2"], {"x"})]


def test_foreach_groups_are_heads_an_empty_job_is_dropped_and_a_missing_head_refused():
    deps = {"a": set(), "h@1": {"a"}, "h@2": {"a"}, "g": {"h@1"}}
    plan = plan_repro(deps, (("src", ("a",)), ("hs", ("h",)), ("again", ("h",)), ("g", ("g",))))
    assert plan == [("src", ["a"], set()), ("hs", ["h@1", "h@2"], {"src"}), ("g", ["g"], {"hs"})]
    with pytest.raises(ReproError, match="no stage q"):
        plan_repro(deps, (("x", ("a",)), ("y", ("q",))))


def test_this_pipeline_runs_each_part_once_what_it_reads_is_done():
    deps = stage_graph(ROOT)
    plan = {name: (stages, reads) for name, stages, reads in plan_repro(deps)}
    # the hand and the object library first; then the synthetic MoCap beside the real takes' conversion (it needs
    # the objects and the hand only), and the frames (which may read the real takes' train objects) after both
    assert plan["sources"] == (["data_sources", "hand_model", "objects"], set())
    assert set(plan["mocap"][0]) == {"raw_mocap", "static_grasps", "obman_seqs"} and plan["mocap"][1] == {"sources"}
    assert plan["real"] == (["real_mocap"], {"sources"})
    assert plan["data"] == (["frames", "cube"], {"sources", "mocap", "real"})
    assert plan["gears"] == (["train_init", "init_joints", "sphere", "train_disp"], {"sources", "data"})
    assert {s.split("@")[0] for s in plan["baselines"][0]} == {"baseline_features", "train_baseline"}
    assert {s.split("@")[0] for s in plan["baseline fits"][0]} == {"predict_baseline", "fit_baseline"}
    assert plan["gears fit"] == (["predict", "fit_mano"], {"sources", "data", "gears"})
    # the size benchmark needs the trained networks only, the pictures GEARS's fits only
    assert plan["size"] == (["size_benchmark"], {"sources", "gears", "baselines"})
    assert plan["render"] == (["render"], {"sources", "data", "gears fit"})
    assert plan["evaluate"] == (["evaluate"], {"sources", "data", "gears fit", "baseline fits"})
    # the real benchmark needs every trained model
    assert plan["real benchmark"] == (["real_benchmark"], {"sources", "data", "gears", "baselines", "real"})
    assert plan["tables"] == (["tables"], {"evaluate", "size", "real benchmark"}) and "rest" not in plan
    order = [s for stages, _ in plan.values() for s in stages]
    assert sorted(order) == sorted(deps)
    for i, s in enumerate(order):
        assert deps[s] <= set(order[:i]), s


def test_a_lane_echoes_its_lines_prefixed_and_its_progress_bars_sparingly():
    out = io.StringIO()
    _echo("x", io.BytesIO(b"Running stage 'a':\n\r 10%|#|\r 50%|##|\r100%|###|\nlast\r\n"), out, 3600.0)
    assert out.getvalue() == "[x] Running stage 'a':\n[x]  10%|#|\n[x] last\n"
    # tqdm's nested bars (its bytes for an outer bar of 2 over an inner one of 2, leave=False)
    nested = (b"\router:   0%|  | 0/2\n\rin:   0%|  | 0/2\x1b[A\n\rin: 100%|##| 2/2 \x1b[A\n\r      \x1b[A"
              b"\router:  50%|# | 1/2\n\rin:   0%|  | 0/2\x1b[A\n\r      \x1b[A\router: 100%|##| 2/2\n"
              b"done\n")
    for every_s, shown in ((3600.0, ["outer:   0%|  | 0/2"]), (0.0, None)):
        out = io.StringIO()
        _echo("x", io.BytesIO(nested), out, every_s)
        lines = out.getvalue().splitlines()
        assert lines[-1] == "[x] done" and all("\x1b" not in line for line in lines)
        if shown is not None:
            assert lines[:-1] == [f"[x] {s}" for s in shown]
        else:   # unthrottled: every bar state, each once
            assert "[x] outer: 100%|##| 2/2" in lines and "[x] in: 100%|##| 2/2 " in lines


def _toy_project(root: Path) -> None:
    """a -> (b1 -> c1), (b2 -> c2) -> d; b1 and b2 each wait for the other's flag file, so the
    run finishes only if they run at the same time."""
    wait = ("import pathlib, sys, time; pathlib.Path(sys.argv[1]).touch(); t = time.time() + 60\n"
            "while not pathlib.Path(sys.argv[2]).exists() and time.time() < t: time.sleep(0.05)\n"
            "assert pathlib.Path(sys.argv[2]).exists(), 'ran alone'\n"
            "pathlib.Path(sys.argv[3]).write_text('done')")
    (root / "wait.py").write_text(wait)
    py = sys.executable
    (root / "dvc.yaml").write_text(textwrap.dedent(f"""\
        stages:
          a: {{cmd: echo a > a.txt, outs: [a.txt]}}
          b1: {{cmd: {py} wait.py flags/1 flags/2 b1.txt, deps: [a.txt, wait.py], outs: [b1.txt]}}
          c1: {{cmd: cp b1.txt c1.txt, deps: [b1.txt], outs: [c1.txt]}}
          b2: {{cmd: {py} wait.py flags/2 flags/1 b2.txt, deps: [a.txt, wait.py], outs: [b2.txt]}}
          c2: {{cmd: cp b2.txt c2.txt, deps: [b2.txt], outs: [c2.txt]}}
          d: {{cmd: cat c1.txt c2.txt > d.txt, deps: [c1.txt, c2.txt], outs: [d.txt]}}
        """))
    (root / "flags").mkdir()


JOBS = (("src", ("a",)), ("x", ("c1",)), ("y", ("c2",)))


def test_the_two_arms_run_at_once_and_a_second_run_has_nothing_to_do(tmp_path):
    from dvc.repo import Repo

    Repo.init(str(tmp_path), no_scm=True)
    _toy_project(tmp_path)
    dvc = str(Path(sys.executable).parent / "dvc")
    out = io.StringIO()
    run_repro(tmp_path, dvc=dvc, jobs=JOBS, out=out)
    assert (tmp_path / "d.txt").read_text() == "done\ndone" or (tmp_path / "d.txt").read_text() == "donedone"
    lines = out.getvalue().splitlines()
    assert "[x] Running stage 'b1':" in lines and "[y] Running stage 'b2':" in lines
    assert "[rest] Running stage 'd':" in lines
    # the lock records every stage: a plain dvc repro finds all of them up to date
    with Repo(str(tmp_path)) as repo:
        assert repo.status() == {}
    out = io.StringIO()
    run_repro(tmp_path, dvc=dvc, jobs=JOBS, out=out)
    assert "Running stage" not in out.getvalue()


def test_a_dvc_yaml_dvc_cannot_read_is_one_line_naming_it(tmp_path):
    from dvc.repo import Repo

    Repo.init(str(tmp_path), no_scm=True)
    (tmp_path / "dvc.yaml").write_text("stages:\n  a: {cmd: false}\n")
    with pytest.raises(ReproError, match="dvc.yaml"):
        stage_graph(tmp_path)


def test_a_failing_job_lets_the_running_one_finish_starts_nothing_after_it_and_fails_the_run(tmp_path):
    from dvc.repo import Repo

    Repo.init(str(tmp_path), no_scm=True)
    _toy_project(tmp_path)
    text = (tmp_path / "dvc.yaml").read_text().replace("cp b1.txt c1.txt", "cp no-such-file c1.txt")
    (tmp_path / "dvc.yaml").write_text(text)
    with pytest.raises(ReproError, match="x \\(exit"):
        run_repro(tmp_path, dvc=str(Path(sys.executable).parent / "dvc"), jobs=JOBS, out=io.StringIO())
    assert (tmp_path / "c2.txt").is_file() and not (tmp_path / "d.txt").exists()


def _fake_dvc(tmp_path: Path, monkeypatch, deps: dict[str, set[str]], waits: dict[str, str]) -> Path:
    """run_repro over ``deps`` with each job's ``dvc repro`` replaced by a process that logs its
    start and end (wall clock) to log/<first stage>; a job in ``waits`` ends only once the flag
    file named there exists, and every job writes its first stage's flag when it starts."""
    import gears.repro as repro

    (tmp_path / "log").mkdir()
    script = ("import pathlib, sys, time; log = pathlib.Path(sys.argv[1]); flag = pathlib.Path(sys.argv[2])\n"
              "log.write_text(f'{time.time()}\\n'); flag.touch(); wait = pathlib.Path(sys.argv[3])\n"
              "t = time.time() + 60\n"
              "while sys.argv[3] != '-' and not wait.exists() and time.time() < t: time.sleep(0.02)\n"
              "time.sleep(0.05); log.write_text(log.read_text() + f'{time.time()}\\n')\n")
    monkeypatch.setattr(repro, "stage_graph", lambda root: deps)

    def fake(dvc, stages, root, **popen):
        first = stages[0]
        wait = str(tmp_path / "flags" / waits[first]) if first in waits else "-"
        return subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "log" / first),
                                 str(tmp_path / "flags" / first), wait], **popen)

    (tmp_path / "flags").mkdir()
    monkeypatch.setattr(repro, "_repro", fake)
    return tmp_path / "log"


def _spans(log: Path) -> dict[str, tuple[float, float]]:
    return {p.name: tuple(map(float, p.read_text().split())) for p in log.iterdir()}


def test_a_job_starts_once_what_it_reads_is_done_not_when_every_earlier_job_is(tmp_path, monkeypatch):
    # long reads only a; y2 and w come after y1; long ends only once w has started, so the run
    # finishes only if w runs beside long, before long's job is done
    deps = {"a": set(), "long": {"a"}, "y1": {"a"}, "y2": {"y1"}, "w": {"y1"}, "z": {"long", "y2"}}
    jobs = tuple((s, (s,)) for s in ("a", "long", "y1", "y2", "w", "z"))
    log = _fake_dvc(tmp_path, monkeypatch, deps, {"long": "w"})
    run_repro(tmp_path, jobs=jobs, lanes=2, out=io.StringIO())
    span = _spans(log)
    for job, reads in deps.items():
        assert all(span[r][1] <= span[job][0] for r in reads), job
    assert span["w"][0] < span["long"][1]
    running = [sum(s <= t < e for s, e in span.values()) for t in (s for s, _ in span.values())]
    assert max(running) == 2


def test_one_lane_runs_one_job_at_a_time(tmp_path, monkeypatch):
    deps = {"a": set(), "b": {"a"}, "c": {"a"}, "d": {"b", "c"}}
    log = _fake_dvc(tmp_path, monkeypatch, deps, {})
    run_repro(tmp_path, jobs=tuple((s, (s,)) for s in deps), lanes=1, out=io.StringIO())
    spans = sorted(_spans(log).values())
    assert len(spans) == 4 and all(e <= s for (_, e), (s, _) in zip(spans, spans[1:]))
