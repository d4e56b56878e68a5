"""One error path: a bad params.yaml or a missing input makes every DVC stage (and ``gears``)
print one line ``name: error: ...`` on stderr and exit 2; the stages' start-up and wrap-up
(:mod:`stages.stage`); the error classes all derive from :class:`pipeline.errors.UserError`."""

from __future__ import annotations

import ast
import importlib
import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from pipeline.errors import UserError, run_command

ROOT = Path(__file__).resolve().parents[1]

# each stage of dvc.yaml and the params.yaml section its own settings dataclass reads
STAGE_SECTIONS = {
    "hand_model": "hand_model", "objects": "objects", "raw_mocap": "raw_mocap", "static_grasps": "static_grasps",
    "obman_seqs": "obman_seqs", "frames": "frames", "cube": "sensor.cube", "train_init": "train_init",
    "init_joints": "init_joints", "sphere": "sensor.sphere", "train_disp": "train_disp", "predict": "predict",
    "fit_mano": "fit_mano", "evaluate": "evaluate", "render": "render",
    # the Table 1 baselines' foreach stages, run for their first item (toch)
    "baseline_features": "baseline_features.toch", "train_baseline": "baselines.toch",
    "predict_baseline": "baselines.toch", "fit_baseline": "fit_mano", "size_benchmark": "size_benchmark",
    "real_mocap": "real_mocap", "real_benchmark": "real_benchmark",
}
# stages whose section may be absent (the inference sections default, as for `gears predict`)
OPTIONAL_SECTIONS = {"predict", "fit_mano", "fit_baseline"}
# stages with no settings of their own (data_sources fingerprints the roots other sections name;
# tables only copies the sections behind each row into its report)
SECTIONLESS = {"data_sources", "tables"}


def _dvc_stage_modules() -> tuple[dict[str, str], dict[str, list[str]]]:
    """stage name -> module of its ``python -m stages.X`` command in dvc.yaml, and for a
    ``foreach`` stage (``python -m stages.X ${item}``) the arguments of its first item."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    out, args = {}, {}
    for name, stage in stages.items():
        cmd = stage.get("do", stage)["cmd"].strip()
        match = re.fullmatch(r"python -m (stages\.\w+)( \$\{item\})?", cmd)
        assert match, f"dvc.yaml stage {name}: cmd {cmd!r} is not python -m stages.X [${{item}}]"
        assert bool(match.group(2)) == ("foreach" in stage), name
        out[name] = match.group(1)
        args[name] = [str(stage["foreach"][0])] if "foreach" in stage else []
    return out, args


STAGES, STAGE_ARGS = _dvc_stage_modules()
# the name a stage's error lines start with: a foreach stage's names its item (stages.X@ITEM)
LABELS = {name: "@".join([name, *args]) for name, args in STAGE_ARGS.items()}


def _params() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def _node(params: dict, dotted: str) -> dict:
    for part in dotted.split("."):
        params = params[part]
    return params


def _with_unknown_key(stage: str) -> str:
    params = _params()
    _node(params, STAGE_SECTIONS[stage])["no_such_key"] = 1
    return yaml.safe_dump(params, sort_keys=False)


def _with_wrong_type(stage: str) -> tuple[str, str]:
    """params.yaml text with the first number of the stage's section replaced by a word, and the key."""
    params = _params()
    cfg = _node(params, STAGE_SECTIONS[stage])
    key = next(k for k, v in cfg.items() if isinstance(v, (int, float)) and not isinstance(v, bool))
    cfg[key] = "many"
    return yaml.safe_dump(params, sort_keys=False), f"{STAGE_SECTIONS[stage]}.{key}"


def _without_section(stage: str) -> str:
    params = _params()
    *parents, last = STAGE_SECTIONS[stage].split(".")
    del (_node(params, ".".join(parents)) if parents else params)[last]
    return yaml.safe_dump(params, sort_keys=False)


def test_the_list_covers_every_dvc_stage():
    assert set(STAGE_SECTIONS) | SECTIONLESS == set(STAGES)
    assert all(module == f"stages.{name}" for name, module in STAGES.items())


# -- in-process: every stage's main() with every kind of bad params.yaml ---------------------

BAD_PARAMS = ["missing", "invalid_yaml", "not_a_mapping", "missing_section", "unknown_key", "wrong_type"]


@pytest.mark.parametrize("case", BAD_PARAMS)
@pytest.mark.parametrize("stage", sorted(STAGES))
def test_bad_params_one_line_exit_2(stage, case, tmp_path, monkeypatch, capsys):
    if stage in SECTIONLESS and case in ("missing_section", "unknown_key", "wrong_type"):
        pytest.skip(f"{stage} has no params section of its own")
    expect = "params.yaml"
    if case == "invalid_yaml":
        (tmp_path / "params.yaml").write_text("hand: [unclosed\n  model_path: x\n")
        expect = "params.yaml: invalid YAML"
    elif case == "not_a_mapping":
        (tmp_path / "params.yaml").write_text("- a list\n")
    elif case == "missing_section":
        if stage in OPTIONAL_SECTIONS:
            pytest.skip(f"{stage}: the {STAGE_SECTIONS[stage]} section may be absent")
        (tmp_path / "params.yaml").write_text(_without_section(stage))
        *parents, last = STAGE_SECTIONS[stage].split(".")
        expect = "".join(f"{p}: " for p in ["params.yaml", *parents]) + f"missing section '{last}'"
    elif case == "unknown_key":
        (tmp_path / "params.yaml").write_text(_with_unknown_key(stage))
        expect = f"params.yaml: unknown key(s) in {STAGE_SECTIONS[stage]}: no_such_key"
    elif case == "wrong_type":
        text, key = _with_wrong_type(stage)
        (tmp_path / "params.yaml").write_text(text)
        expect = f"params.yaml: {key} must be"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [STAGES[stage], *STAGE_ARGS[stage]])
    module = importlib.import_module(STAGES[stage])
    assert module.main() == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.endswith("\n"), err
    assert err.startswith(f"stages.{LABELS[stage]}: error: {expect}"), err
    assert list(tmp_path.iterdir()) == ([] if case == "missing" else [tmp_path / "params.yaml"])


# -- the real entry point: `python -m stages.X` as DVC runs it -------------------------------

def _run_module(module: str, cwd: Path, args: list[str] = ()) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def subprocess_runs(tmp_path_factory, open_hand_path):
    """(stage, case) -> (completed process, its working directory), run in parallel: every
    stage with an unknown key in its section; one stage without a params.yaml, one with
    invalid YAML (the in-process tests above cover those for every stage); the two training
    stages with a valid params.yaml and no data/."""
    jobs = []
    for stage in STAGE_SECTIONS:
        jobs.append((stage, "unknown_key", _with_unknown_key(stage)))
    jobs += [("data_sources", "missing", None), ("train_disp", "invalid_yaml", "a: [\n")]
    with_hand = _params()
    with_hand["hand"]["model_path"] = str(open_hand_path)
    jobs += [("train_init", "no_data", yaml.safe_dump(with_hand, sort_keys=False)),
             ("train_disp", "no_data", (ROOT / "params.yaml").read_text())]

    def run(job):
        stage, case, text = job
        cwd = tmp_path_factory.mktemp(f"{stage}_{case}")
        if text is not None:
            (cwd / "params.yaml").write_text(text)
        return (stage, case), (_run_module(STAGES[stage], cwd, STAGE_ARGS[stage]), cwd)

    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 1)) as pool:
        return dict(pool.map(run, jobs))


def _one_error_line(proc: subprocess.CompletedProcess, stage: str) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"stages.{LABELS[stage]}: error: "), proc.stderr
    return lines[0]


@pytest.mark.parametrize("stage", sorted(STAGE_SECTIONS))
def test_stage_command_unknown_key(stage, subprocess_runs):
    proc, _ = subprocess_runs[stage, "unknown_key"]
    line = _one_error_line(proc, stage)
    assert f"params.yaml: unknown key(s) in {STAGE_SECTIONS[stage]}: no_such_key" in line


def test_stage_command_missing_and_invalid_params(subprocess_runs):
    missing, _ = subprocess_runs["data_sources", "missing"]
    assert "params.yaml: params file not found" in _one_error_line(missing, "data_sources")
    invalid, _ = subprocess_runs["train_disp", "invalid_yaml"]
    assert "params.yaml: invalid YAML" in _one_error_line(invalid, "train_disp")


@pytest.mark.parametrize("stage, missing", [("train_init", "data/frames"), ("train_disp", "data/hand")])
def test_training_stage_without_its_data(stage, missing, subprocess_runs):
    """The line names the first input the stage found missing: train_init (given a hand
    model) its frames cache, train_disp the default hand model."""
    proc, cwd = subprocess_runs[stage, "no_data"]
    line = _one_error_line(proc, stage)
    path = line.removeprefix(f"stages.{LABELS[stage]}: error: ").split(":")[0]
    assert path.startswith(missing) and not (cwd / path).exists(), line
    assert "No such file or directory" in line or "not found" in line, line
    assert not (cwd / "metrics").exists() and not (cwd / "timings").exists()


# -- the structure behind it -----------------------------------------------------------------

def _stage_files() -> list[Path]:
    return [ROOT / f"{module.replace('.', '/')}.py" for module in STAGES.values()]


@pytest.mark.parametrize("file", _stage_files(), ids=lambda f: f.stem)
def test_stage_module_runs_through_run_stage(file):
    """main() is ``return run_stage(<its name>, ...)`` and ``__main__`` is ``exit_process(main())``;
    no stage reads params.yaml, sets up logging or times itself on its own."""
    source = file.read_text()
    tree = ast.parse(source)
    main = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main")
    assert len(main.body) == 1 and isinstance(main.body[0], ast.Return)
    call = main.body[0].value
    assert isinstance(call, ast.Call) and getattr(call.func, "id", None) == "run_stage"
    assert ast.literal_eval(call.args[0]) == file.stem
    guard = tree.body[-1]
    assert isinstance(guard, ast.If) and ast.unparse(guard.test) == "__name__ == '__main__'"
    assert [ast.unparse(s) for s in guard.body] == ["exit_process(main())"]
    for banned in ("load_params(", "basicConfig(", "run_command(", '"seconds"', "'seconds'"):
        assert banned not in source, f"{file.name}: {banned}"


def test_run_stage_writes_metrics_and_timings_apart(tmp_path, monkeypatch):
    from stages.stage import run_stage

    monkeypatch.chdir(tmp_path)
    (tmp_path / "params.yaml").write_text("demo: {answer: 42}\n")

    def body(params, timings):
        timings["part"] = 0.5
        return {"answer": params["demo"]["answer"]}

    assert run_stage("demo", body, "metrics/demo.json") == 0
    assert json.loads((tmp_path / "metrics/demo.json").read_text()) == {"answer": 42}
    record = json.loads((tmp_path / "timings/demo.json").read_text())
    assert set(record) == {"stage", "seconds", "finished_at", "parts"}
    assert record["stage"] == "demo" and record["seconds"] >= 0 and record["parts"] == {"part": 0.5}
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", record["finished_at"])
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["demo.json", "demo.json", "params.yaml"]
    assert "/timings/" in (ROOT / ".gitignore").read_text().split()


def test_timings_are_not_a_dvc_output():
    text = (ROOT / "dvc.yaml").read_text()
    assert "timings" not in text


def test_errors_module_imports_only_the_standard_library():
    tree = ast.parse((ROOT / "pipeline/errors.py").read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "relative import in pipeline/errors.py"
            imported.add(node.module.split(".")[0])
    assert imported <= set(sys.stdlib_module_names) | {"__future__"}, imported
    assert not imported & {"pipeline", "model", "stages", "gears"}


def test_every_bad_input_error_is_a_user_error():
    from gears.bench.metrics import BenchError
    from model.fit_mano import FitInputError
    from model.model_inputs import ModelSettingsError
    from model.model_io import ModelFileError
    from model.predict_io import OutputDirError
    from model.train import CheckpointError
    from model.trajectory import TrajectoryInputError
    from pipeline.data.feature_cache import CacheError
    from pipeline.data.intercap.smplx_hand import ModelRequiredError
    from pipeline.data.records import DataFormatError
    from pipeline.hand.model_file import HandModelFileError
    from pipeline.params import ParamsError
    from pipeline.safe_pickle import UnsafePickleError

    errors = [BenchError, FitInputError, ModelSettingsError, ModelFileError, OutputDirError, CheckpointError,
              TrajectoryInputError, CacheError, ModelRequiredError, DataFormatError, HandModelFileError,
              ParamsError, UnsafePickleError]
    assert [e.__name__ for e in errors if not issubclass(e, UserError)] == []
    # the second bases that callers catch are kept
    import pickle
    assert issubclass(UnsafePickleError, pickle.UnpicklingError)
    assert all(issubclass(e, ValueError) for e in (HandModelFileError, DataFormatError, CacheError, ParamsError,
                                                    ModelRequiredError, ModelFileError, FitInputError))


def test_every_error_class_in_the_code_is_listed():
    """Any *Error class defined in pipeline/, model/, gears/ derives from UserError."""
    found = []
    for folder in ("pipeline", "model", "stages", "gears"):
        for file in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.parse(file.read_text()).body:
                if isinstance(node, ast.ClassDef) and node.name.endswith("Error") and node.name != "UserError":
                    module = ".".join(file.relative_to(ROOT).with_suffix("").parts)
                    found.append(getattr(importlib.import_module(module), node.name))
    assert len(found) >= 13
    assert [e.__name__ for e in found if not issubclass(e, UserError)] == []


def test_no_system_exit_for_bad_input():
    for folder in ("pipeline", "model", "stages", "gears"):
        for file in sorted((ROOT / folder).rglob("*.py")):
            assert "SystemExit" not in file.read_text(), file


def test_run_command_one_line(capsys):
    def raises(exc):
        def main():
            raise exc
        return main

    assert run_command(raises(UserError("a.yaml: first line\n  second line")), "tool") == 2
    assert capsys.readouterr().err == "tool: error: a.yaml: first line second line\n"
    assert run_command(raises(FileNotFoundError(2, "No such file or directory", "data/x.parquet")), "tool") == 2
    assert capsys.readouterr().err == "tool: error: data/x.parquet: No such file or directory\n"
    assert run_command(raises(IsADirectoryError(21, "Is a directory", "data")), "tool") == 2
    assert capsys.readouterr().err == "tool: error: data: Is a directory\n"
    with pytest.raises(KeyError):  # a bug keeps its traceback
        run_command(raises(KeyError("x")), "tool")
    assert run_command(lambda: 0, "tool") == 0


def test_dataclass_params_checks_types():
    from dataclasses import dataclass

    from pipeline.params import ParamsError, dataclass_params

    @dataclass(frozen=True)
    class Demo:
        count: int = 1
        scale: float = 0.5
        flag: bool = True
        names: tuple[str, ...] = ("a",)
        center: tuple[float, float, float] | None = None

    assert dataclass_params(Demo, {"count": 3, "scale": 2, "names": ["x", "y"], "center": [0, 1.5, 2]}, "demo") == \
        Demo(count=3, scale=2, names=("x", "y"), center=(0, 1.5, 2))
    for key, value in [("count", "3"), ("count", 2.5), ("count", True), ("scale", "5e-4"), ("flag", 1),
                       ("names", "x"), ("names", [1]), ("center", [0, 1]), ("center", "origin")]:
        with pytest.raises(ParamsError, match=rf"^params.yaml: demo\.{key} must be .*, got "):
            dataclass_params(Demo, {key: value}, "demo")
    with pytest.raises(ParamsError, match="^params.yaml: demo must be a mapping"):
        dataclass_params(Demo, ["count"], "demo")


def test_gears_bad_params_one_line(tmp_path, capsys):
    from gears.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("predict: [\n")
    rc = main(["predict", "--params", str(bad), "--trajectory", "t.npz", "--object", "o.ply", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith(f"gears: error: {bad}: invalid YAML"), err
    missing = tmp_path / "none.yaml"
    rc = main(["bench", "predict", "--params", str(missing)])
    err = capsys.readouterr().err
    assert rc == 2 and err == f"gears: error: {missing}: params file not found (run from the project root)\n", err


@pytest.mark.parametrize("stage", sorted(s for s, a in STAGE_ARGS.items() if a))
@pytest.mark.parametrize("argv", [[], ["no_such_method"], ["toch", "grip"]])
def test_foreach_stage_needs_one_known_item(stage, argv, tmp_path, monkeypatch, capsys):
    (tmp_path / "params.yaml").write_text((ROOT / "params.yaml").read_text())
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [STAGES[stage], *argv])
    assert importlib.import_module(STAGES[stage]).main() == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith(f"stages.{stage}: error: usage: python -m {STAGES[stage]} ITEM"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.yaml"]


def test_exit_process_exits_with_the_status_after_flushing_and_atexit(tmp_path):
    """A stage's ``__main__`` ends through exit_process: the status is kept, buffered output
    and files are flushed, atexit handlers run, and the objects alive were frozen first (so
    the shutdown's collections skip them)."""
    probe = tmp_path / "atexit.txt"
    code = (
        "import atexit, gc, sys\n"
        "from pipeline.errors import exit_process\n"
        f"atexit.register(lambda: open({str(probe)!r}, 'w').write(str(gc.get_freeze_count())))\n"
        f"out = open({str(tmp_path / 'buffered.txt')!r}, 'w'); out.write('kept')\n"
        "sys.stdout.write('unflushed line')\n"
        "exit_process(3)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    assert done.stdout == "unflushed line"
    assert int(probe.read_text()) > 0
    assert (tmp_path / "buffered.txt").read_text() == "kept"
