"""`dvc repro` on a fresh copy of the repository, through DVC's Python API."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from dvc.repo import Repo
from dvc.repo.graph import get_subgraph_of_nodes

from gears.ablations import run_ablations
from pipeline.hand.model_file import read_hand_model
from pipeline.hand.open_hand.build import build_open_hand
from tests.import_graph import import_closure, read_stages, stage_module

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def repo_copy(tmp_path, monkeypatch):
    """The tracked files of this checkout in a new git repo (like a fresh clone)."""
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    dest = tmp_path / "repo"
    for name in files:
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    # tiny params: primitives, a few sequences and grasps
    params = yaml.safe_load((dest / "params.yaml").read_text())
    params["objects"].update(source="primitives", sample_points=2048)
    params["raw_mocap"].update(objects=list(TINY_OBJECTS), sequences_per_train_object=1, subjects=2, workers=1)
    params["static_grasps"].update(grasps_per_object=1, workers=1)
    params["frames"].update(workers=1)
    params["sensor"]["cube"].update(workers=1, sample_points=2048, n_points=500)
    params["obman_seqs"].update(workers=1)
    params["sensor"]["sphere"].update(workers=1)
    tiny_training = dict(epochs=1, batch_size=4, t0=1, threads=1)
    params["train_init"].update(tiny_training, cube_points=64, stride=30)
    params["train_disp"].update(tiny_training, stride=30)
    params["init_joints"].update(train_mode="none")   # the primitives are all train objects: no val to calibrate on
    params["predict"].update(splits=["train"])        # ... and no test objects: score the train split
    params["evaluate"].update(splits=["train"])
    params["render"].update(splits=["train"], sequences=1, video_splits=["train"])
    params["baseline_features"].update(workers=1)
    params["baseline_features"]["grip"].update(bps_points=32)
    params["baselines"]["grip"].update(cnet_epochs=1, rnet_epochs=1, width=32, rnet_width=32, threads=1)
    params["baselines"]["manipnet"].update(epochs=1, encoder=32, threads=1)
    params["baselines"]["toch"].update(epochs=1, threads=1)
    params["size_benchmark"].update(objects=["cylinder_can"], scales=[1.5], large=[], workers=1)
    (dest / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "copy"]):
        subprocess.run(cmd, cwd=dest, check=True)
    # stage commands run `python`: make it this interpreter
    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.chdir(dest)
    return dest


TINY_OBJECTS = ("cylinder_can", "box_flat")
TRAINING = ("train_init", "init_joints", "sphere", "train_disp")
EVALUATION = ("predict", "fit_mano", "evaluate", "render", "tables")
SIZE = "size_benchmark"   # GEARS's models, the baselines' and the fit: re-run with any of them
# ... and so does the real benchmark (it also reads data/frames); the primitives library has none of the real
# takes' objects, so real_mocap converts no take here and the benchmark scores none (tests/test_real_benchmark.py
# runs both on real takes)
BENCHMARKS = (SIZE, "real_benchmark")
METHODS = ("toch", "manipnet", "grip")
BASELINES = tuple(f"{stage}@{m}" for stage in ("baseline_features", "train_baseline", "predict_baseline", "fit_baseline")
                  for m in METHODS)


def _set_param(repo_dir: Path, dotted: str, value) -> None:
    params = yaml.safe_load((repo_dir / "params.yaml").read_text())
    *path, key = dotted.split(".")
    node = params
    for name in path:
        node = node[name]
    node[key] = value
    (repo_dir / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def _ran(repo, *targets: str, **options) -> set[str]:
    """The stages a repro (of ``targets``, with ``options``) ran, but data_sources (it always runs)."""
    return {s.addressing for s in repo.reproduce(*targets, **options)} - {"data_sources"}


def _stale(repo, dotted: str | None = None, value=None) -> set[str]:
    """The stages DVC finds stale (but data_sources) and every stage after them in its graph
    (what ``dvc repro --downstream`` of them covers).

    With a param given, it is set, the stale stages read, and params.yaml put back as it was.
    """
    params = Path(repo.root_dir) / "params.yaml"
    before = params.read_bytes()
    if dotted is not None:
        _set_param(Path(repo.root_dir), dotted, value)
    try:
        stale = set(repo.status()) - {"data_sources"}
    finally:
        params.write_bytes(before)
    if not stale:
        return set()
    graph = repo.index.graph
    sources = [stage for stage in graph.nodes if stage.addressing in stale]
    return {stage.addressing for stage in get_subgraph_of_nodes(graph, sources, downstream=True).nodes}


def test_repro_runs_then_is_up_to_date_and_reruns_only_what_changed(repo_copy):
    with Repo(str(repo_copy)) as repo:
        ran = repo.reproduce()
        assert {s.addressing for s in ran} == {"data_sources", "hand_model", "objects", "raw_mocap", "static_grasps",
                                               "obman_seqs", "frames", "cube", *TRAINING, *EVALUATION,
                                               *BASELINES, *BENCHMARKS, "real_mocap"}
        assert (repo_copy / "models/init.pt").is_file() and (repo_copy / "models/disp.pt").is_file()
        assert (repo_copy / "dvclive/train_disp/plots/metrics/train/loss.tsv").is_file()
        scored = json.loads((repo_copy / "metrics/eval.json").read_text())["train"]
        assert set(scored) >= {"full", "init_only", "per_object", *METHODS} and set(scored["minus_full"]) >= set(METHODS)
        assert "| ManipNet |" in (repo_copy / "reports/tables.md").read_text()
        assert (repo_copy / "reports/plots/table1_train.png").is_file()
        drawn = repo_copy / "plots/predict/train"
        assert list(drawn.glob("*.png")) and list(drawn.glob("*.mp4"))
        model = read_hand_model(repo_copy / "data/hand/open_hand_right.pkl")
        metrics = json.loads((repo_copy / "metrics/hand_model.json").read_text())
        assert metrics["vertices"] == model.num_vertices and metrics["watertight"]
        assert (repo_copy / "plots/open_hand_right.png").stat().st_size > 10_000
        again = repo.reproduce()   # data_sources always runs (fingerprints), and finds nothing changed
        assert [s.addressing for s in again] == ["data_sources"]
        assert repo.status() == {"data_sources": ["always changed"]}
        # make tables: a Table 3 row run as a real DVC experiment, the workspace left alone
        before = (repo_copy / "metrics/eval.json").read_bytes()
        assert run_ablations(repo_copy, ["iterative"]) == ["iterative"]
        record = json.loads((repo_copy / "reports/ablations/iterative.json").read_text())
        assert record["overrides"] == {"predict.refine_iterations": 1} and set(record["segments"]) == {"train"}
        assert (repo_copy / "metrics/eval.json").read_bytes() == before
        assert run_ablations(repo_copy, ["iterative"]) == []          # recorded: not run again
        repo.reproduce("tables")
        row = next(line for line in (repo_copy / "reports/tables.md").read_text().splitlines()
                   if line.startswith("| iterative refinement"))
        assert "not run" not in row and "stale" not in row and row.count("[") == 2, row
        assert repo.status() == {"data_sources": ["always changed"]}
        # editing a code file makes exactly the stages that import it stale (deps follow the code)
        for rel in ("pipeline/geometry/object_field.py", "model/fit_mano.py", "pipeline/data/splits.py"):
            importers = {name for name, stage in read_stages(repo_copy).items()
                         if repo_copy / rel in import_closure(stage_module(stage), repo_copy)}
            assert importers, rel
            source = (repo_copy / rel).read_text()
            (repo_copy / rel).write_text(source + "\n# edited\n")
            assert set(repo.status()) - {"data_sources"} == importers, rel
            (repo_copy / rel).write_text(source)
        assert repo.status() == {"data_sources": ["always changed"]}
        manifest = pd.read_parquet(repo_copy / "data/raw_mocap/manifest.parquet")
        assert set(manifest["object"]) == set(TINY_OBJECTS)
        seqs = pd.read_parquet(repo_copy / "data/obman_seqs/manifest.parquet")
        assert len(seqs) > 0 and seqs["written"].any()
        frames = pd.read_parquet(repo_copy / "data/frames/sequences.parquet")
        assert set(frames["origin"]) == {"mocap", "obman"}
        assert json.loads((repo_copy / "metrics/cube.json").read_text())["frames"] > 0
        # training params re-run training only: train_disp alone, or the initializer and what
        # sits on its joints; never frames, cube (and the sphere only after the initializer).
        # One change is run for real: DVC runs what the graph puts after it, and the retrained
        # model changes every output after it; the others are read off DVC's status and graph
        # (the stages whose params changed, and everything after them), without running them
        _set_param(repo_copy, "train_disp.lr", 0.0021)
        assert _stale(repo) == {"train_disp", *EVALUATION, *BENCHMARKS}
        assert _ran(repo) == {"train_disp", *EVALUATION, *BENCHMARKS}
        assert _stale(repo, "train_init.lr", 0.0031) == {*TRAINING, *EVALUATION, *BENCHMARKS}
        assert _stale(repo, "sensor.sphere.k", 32) == {"sphere", "train_disp", *EVALUATION, *BENCHMARKS}
        # a fitting weight re-runs the fit and the scores only
        assert _stale(repo, "fit_mano.smooth", 0.2) == {"fit_mano", "evaluate", "render", "tables", *BENCHMARKS,
                                                        *(f"fit_baseline@{m}" for m in METHODS)}
        # the pictures and the scores are apart: a drawing param re-runs the render stage alone,
        # a scoring param never it
        assert _stale(repo, "render.frames", 1) == {"render"}
        assert _stale(repo, "evaluate.iv_pitch", 0.004) == {"evaluate", "tables"}
        # a baseline's training param re-runs its training and what follows, never its features
        assert _stale(repo, "baselines.grip.lr", 0.002) == {"train_baseline@grip", "predict_baseline@grip",
                                                            "fit_baseline@grip", "evaluate", "tables", *BENCHMARKS}
        # a frames param re-runs the frames and what follows
        assert _stale(repo, "frames.max_wrist_distance", 0.45) == {"frames", "cube", *TRAINING, *EVALUATION,
                                                                   *BASELINES, *BENCHMARKS}
        # a MoCap param re-runs raw_mocap and what reads it (obman_seqs measures its wrist travel on it)
        assert _stale(repo, "raw_mocap.release_fraction", 0.0) == {"raw_mocap", "obman_seqs", "frames", "cube",
                                                                   *TRAINING, *EVALUATION, *BASELINES, *BENCHMARKS}
        assert repo.status() == {"data_sources": ["always changed"]}   # every param set back
        # a cube param re-runs the cube and the training on it, not the baselines: they read only
        # the cube stage's object samples, which the side does not change (DVC compares their
        # hashes, so the cube is run for real before the stale stages are read)
        _set_param(repo_copy, "sensor.cube.side", 0.2)
        assert _ran(repo, "cube", single_item=True) == {"cube"}
        assert _stale(repo) | {"cube"} == {"cube", *TRAINING, *EVALUATION, *BENCHMARKS}
    # the same params give the same model as building it here; the comparison is numeric,
    # since vectorized sin/cos can differ in the last bit between processes
    built = build_open_hand()
    for name in ("v_template", "faces", "shapedirs", "j_regressor", "weights", "tip_vertex_ids", "hands_mean"):
        np.testing.assert_allclose(getattr(model, name), getattr(built, name), atol=1e-9, err_msg=name)
    np.testing.assert_allclose(model.hands_components, built.hands_components, atol=1e-5)
