"""`gears repro` (`make repro`): the pipeline split into the shared stages, the two arms run side
by side and the rest, checked on toy graphs with known answers, on this repository's dvc.yaml,
and end to end on a tiny DVC project whose two arms can only finish if they run at once."""

from __future__ import annotations

import io
import sys
import textwrap
from pathlib import Path

import pytest

from gears.repro import ReproError, _echo, plan_repro, run_repro, stage_graph

ROOT = Path(__file__).resolve().parents[1]


def test_a_diamond_splits_into_its_source_two_arms_and_its_sink():
    deps = {"a": set(), "b1": {"a"}, "c1": {"b1"}, "b2": {"a"}, "c2": {"b2", "a"}, "d": {"c1", "c2"}}
    first, lanes, last = plan_repro(deps, (("x", ("c1",)), ("y", ("c2",))))
    assert first == ["a"] and lanes == [("x", ["b1", "c1"]), ("y", ["b2", "c2"])] and last == ["d"]


def test_a_stage_both_arms_need_runs_first_with_its_ancestors_and_foreach_groups_are_heads():
    deps = {"a": set(), "s": {"a"}, "t": {"s"}, "g": {"t"}, "h@1": {"t"}, "h@2": {"a"}, "z": set()}
    first, lanes, last = plan_repro(deps, (("x", ("g",)), ("y", ("h",))))
    assert first == ["a", "s", "t"] and lanes == [("x", ["g"]), ("y", ["h@1", "h@2"])] and last == ["z"]


def test_a_stage_read_across_the_arms_runs_first_and_a_missing_arm_is_refused():
    with pytest.raises(ReproError, match="no stage q"):
        plan_repro({"a": set()}, (("x", ("a",)), ("y", ("q",))))
    # c2 reads c1: as heads of arms c1 and b2 nothing is shared but a
    deps = {"a": set(), "c1": {"a"}, "b2": {"a"}, "c2": {"b2", "c1"}}
    first, lanes, _ = plan_repro(deps, (("x", ("c1",)), ("y", ("b2",))))
    assert first == ["a"] and lanes == [("x", ["c1"]), ("y", ["b2"])]
    # as heads c1 and c2 both arms need c1: it runs first, not in the other process
    first, lanes, _ = plan_repro(deps, (("x", ("c1",)), ("y", ("c2",))))
    assert first == ["a", "c1"] and lanes == [("x", []), ("y", ["b2", "c2"])]


def test_this_pipeline_runs_the_data_stages_first_then_gears_beside_the_baselines():
    deps = stage_graph(ROOT)
    first, lanes, last = plan_repro(deps)
    assert set(first) == {"data_sources", "hand_model", "objects", "raw_mocap", "static_grasps", "obman_seqs",
                          "frames", "cube"}
    (gears_name, gears), (base_name, baselines) = lanes
    assert gears_name == "gears" and set(gears) == {"train_init", "init_joints", "sphere", "train_disp", "predict",
                                                    "fit_mano"}
    assert base_name == "baselines" and {s.split("@")[0] for s in baselines} == {
        "baseline_features", "train_baseline", "predict_baseline", "fit_baseline"} and len(baselines) == 12
    assert set(last) == {"evaluate", "render", "size_benchmark", "tables"}
    order = first + gears + baselines + last
    assert sorted(order) == sorted(deps)
    for stages in (first + gears, first + baselines, order):
        for i, s in enumerate(stages):
            assert deps[s] <= set(stages[:i]), s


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


def test_the_two_arms_run_at_once_and_a_second_run_has_nothing_to_do(tmp_path):
    from dvc.repo import Repo

    Repo.init(str(tmp_path), no_scm=True)
    _toy_project(tmp_path)
    dvc = str(Path(sys.executable).parent / "dvc")
    out = io.StringIO()
    run_repro(tmp_path, dvc=dvc, arms=(("x", ("c1",)), ("y", ("c2",))), out=out)
    assert (tmp_path / "d.txt").read_text() == "done\ndone" or (tmp_path / "d.txt").read_text() == "donedone"
    lines = out.getvalue().splitlines()
    assert "[x] Running stage 'b1':" in lines and "[y] Running stage 'b2':" in lines
    # the lock records every stage: a plain dvc repro finds all of them up to date
    with Repo(str(tmp_path)) as repo:
        assert repo.status() == {}
    out = io.StringIO()
    run_repro(tmp_path, dvc=dvc, arms=(("x", ("c1",)), ("y", ("c2",))), out=out)
    assert "Running stage" not in out.getvalue()


def test_a_dvc_yaml_dvc_cannot_read_is_one_line_naming_it(tmp_path):
    from dvc.repo import Repo

    Repo.init(str(tmp_path), no_scm=True)
    (tmp_path / "dvc.yaml").write_text("stages:\n  a: {cmd: false}\n")
    with pytest.raises(ReproError, match="dvc.yaml"):
        stage_graph(tmp_path)


def test_a_failing_arm_lets_the_other_finish_then_fails_the_run(tmp_path):
    from dvc.repo import Repo

    Repo.init(str(tmp_path), no_scm=True)
    _toy_project(tmp_path)
    text = (tmp_path / "dvc.yaml").read_text().replace("cp b1.txt c1.txt", "cp no-such-file c1.txt")
    (tmp_path / "dvc.yaml").write_text(text)
    with pytest.raises(ReproError, match="x \\(exit"):
        run_repro(tmp_path, dvc=str(Path(sys.executable).parent / "dvc"), arms=(("x", ("c1",)), ("y", ("c2",))),
                  out=io.StringIO())
    assert (tmp_path / "c2.txt").is_file() and not (tmp_path / "d.txt").exists()
