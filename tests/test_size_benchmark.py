"""The size-generalization benchmark (model/size_benchmark.py, stages/size_benchmark.py): its
objects are exactly the scaled test objects and 30-60 cm large ones, the dataset's synthesizer
makes takes that touch a scaled object, and the stage runs end to end on one small object with
one take and stand-in GEARS networks (the Table 1 baselines are left out here: they need
trained model files)."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pandas as pd
import pytest
import torch
import trimesh
import yaml

from model.model_io import save_model
from model.scoring import score_split, summary
from model.size_benchmark import (BenchmarkObject, SizeBenchmarkError, SizeBenchmarkParams, benchmark_split,
                                  group_summaries, large_name, plan_objects, scaled_name, write_benchmark_library)
from pipeline.data.grab import iter_grab
from pipeline.data.mesh_file import read_mesh
from pipeline.data.objects import ObjectMesh, primitive_objects, read_index, read_object_mesh, write_library
from pipeline.data.splits import object_split
from pipeline.errors import UserError
from pipeline.hand.layer import HandModel, model_with_template
from pipeline.hand.model_file import read_hand_model
from pipeline.params import ParamsError, dataclass_params
from tests.oracle_models import oracle_init_net, oracle_inputs, zero_disp_net
from tests.stage_runs import run_stages

CENTER = (-0.08, -0.01, 0.02)


def _library(path, names_and_primitives):
    """A tiny object library: each (name, primitive) pair the primitive under that name."""
    prims = {o.name: o for o in primitive_objects()}
    write_library([ObjectMesh(n, "primitive", prims[p].mesh) for n, p in names_and_primitives], path, 1024, 0)
    return path


def test_names_have_no_underscore_and_leave_the_held_out_splits():
    assert scaled_name("mug", 1.5) == "mugx1p5" and scaled_name("fryingpan", 2.0) == "fryingpanx2"
    assert large_name("primitive:torus_ring", 0.40) == "torusring40cm"
    for name in (scaled_name("mug", 1.5), large_name("primitive:cylinder_thin", 0.45)):
        assert "_" not in name and object_split(name) == "train"
    assert benchmark_split(["mugx2", "torusring40cm"]) == "train"


def test_scaled_extents_are_scale_times_the_originals_and_large_ones_30_to_60_cm(tmp_path):
    lib = _library(tmp_path / "lib", [("mug", "cylinder_can"), ("camera", "box_flat"), ("hammer", "capsule_handle")])
    p = SizeBenchmarkParams(scales=(1.5, 2.0), large=(("primitive:torus_ring", 0.40), ("hammer", 0.55)))
    plan = plan_objects(lib, p)
    # objects: null takes the library's test objects (mug, camera), not the train one (hammer)
    assert [(o.name, o.group) for o in plan[:4]] == [("mugx1p5", "x1p5"), ("camerax1p5", "x1p5"),
                                                    ("mugx2", "x2"), ("camerax2", "x2")]
    index = write_benchmark_library(lib, plan, tmp_path / "bench", 2048, 0)
    assert list(index["name"]) == [o.name for o in plan] and set(index["split"]) == {"train"}
    for o in plan:
        mesh = trimesh.load(tmp_path / "bench" / "meshes" / f"{o.name}.ply", process=False)
        original = read_object_mesh(lib, o.base) if not o.base.startswith("primitive:") else \
            {x.name: x.mesh for x in primitive_objects()}[o.base.split(":")[1]]
        if o.group == "large":
            assert 0.30 <= mesh.extents.max() <= 0.60
            np.testing.assert_allclose(mesh.extents.max(), {"torusring40cm": 0.40, "hammer55cm": 0.55}[o.name],
                                       rtol=2.5e-7)
        # exactly scale x, to the float32 the PLY files store (one rounding of each side)
        np.testing.assert_allclose(mesh.extents, o.scale * original.extents, rtol=2.5e-7, atol=0)
        np.testing.assert_allclose(mesh.bounds.mean(0), 0.0, atol=1e-7)          # centred, as the library is
    # the synthesizer's index and samples are there, and the groups
    assert set(read_index(tmp_path / "bench")["name"]) == {o.name for o in plan}
    samples = pd.read_parquet(tmp_path / "bench" / "samples.parquet")
    big = samples[samples["object"] == "torusring40cm"][["x", "y", "z"]].to_numpy()
    assert len(big) == 2048 and np.ptp(big[:, 0]) > 0.39
    bench = pd.read_parquet(tmp_path / "bench" / "benchmark.parquet")
    assert dict(zip(bench["name"], bench["group"]))["hammer55cm"] == "large"


def test_bad_settings_are_user_errors_naming_the_file(tmp_path):
    lib = _library(tmp_path / "lib", [("mug", "cylinder_can")])
    with pytest.raises(SizeBenchmarkError, match="index.parquet: no object 'vase'"):
        plan_objects(lib, SizeBenchmarkParams(objects=("vase",)))
    with pytest.raises(SizeBenchmarkError, match="no primitive 'blob'"):
        plan_objects(lib, SizeBenchmarkParams(large=(("primitive:blob", 0.4),)))
    with pytest.raises(SizeBenchmarkError, match="index.parquet: no test objects to scale"):
        plan_objects(_library(tmp_path / "train_only", [("hammer", "capsule_handle")]), SizeBenchmarkParams(large=()))
    with pytest.raises(SizeBenchmarkError, match="held-out names|twice"):
        plan_objects(lib, SizeBenchmarkParams(scales=(1.5, 1.5)))
    for cfg in ({"scales": [0.5]}, {"large": [["primitive:torus_ring", 0.9]]}, {"methods": ["toch"]}, {"takes": 0}):
        with pytest.raises(ParamsError, match="size_benchmark"):
            dataclass_params(SizeBenchmarkParams, cfg, "size_benchmark")
    assert issubclass(SizeBenchmarkError, UserError)


def test_group_summaries_pool_each_groups_objects():
    def row(variant, seq, obj, values):
        v = np.asarray(values, float)
        return {"variant": variant, "sequence": seq, "object": obj, "frames": len(v),
                **{f"{k}_per_frame": v for k in ("mpjpe_mm", "mpjpe20_mm", "pd_mm", "iv_cm3", "ciou_pct")},
                **{k: v.mean() for k in ("mpjpe_mm", "mpjpe20_mm", "pd_mm", "iv_cm3", "ciou_pct")}}
    scores = pd.DataFrame([row("full", "a", "mugx2", [1, 2]), row("grip", "a", "mugx2", [3, 4]),
                           row("full", "b", "torusring40cm", [5.0]), row("grip", "b", "torusring40cm", [9.0])])
    objects = pd.DataFrame([dict(BenchmarkObject("mugx2", "x2", "mug", 2.0).__dict__),
                            dict(BenchmarkObject("torusring40cm", "large", "primitive:torus_ring", 3.5).__dict__)])
    out = group_summaries(scores, objects)
    assert list(out) == ["x2", "large"]
    assert out["x2"]["full"]["mpjpe_mm"] == 1.5 and out["x2"]["grip"]["pd_mm"] == 3.5
    assert out["x2"]["minus_full"]["grip"]["mpjpe_mm"] == {"diff": 2.0, "ci95": [2.0, 2.0]}
    assert out["large"]["frames"] == 1 and out["large"]["objects"] == {"torusring40cm": "primitive:torus_ring"}


@pytest.fixture(scope="module")
def ran(tmp_path_factory, open_hand, open_hand_path):
    """The stage in a tiny project: one test object (a can named 'mug'), scaled x1.5, one take,
    stand-in networks (the initializer outputs a fixed slightly small flat hand, the
    displacement network adds 0), no baselines."""
    root = tmp_path_factory.mktemp("size_project")
    _library(root / "data" / "objects", [("mug", "cylinder_can")])
    hand = HandModel(open_hand)
    local = zero_disp_net(hand).template_joints.numpy() * 0.95
    init, disp = oracle_init_net(local), zero_disp_net(hand)
    save_model(init, root / "models" / "init.pt",
               oracle_inputs(init, open_hand_path, sample_points=2048, center=CENTER, cube_points=64))
    save_model(disp, root / "models" / "disp.pt", oracle_inputs(disp, open_hand_path, sample_points=2048, sphere_k=32))
    params = {"hand": {"model_path": str(open_hand_path)},
              "objects": {"source": "primitives", "sample_points": 1024, "seed": 0},
              "raw_mocap": {"seed": 0, "subjects": 2, "left_fraction": 0.0, "release_fraction": 0.0, "workers": 1},
              "frames": {"fps": 30, "workers": 1, "obman_roots": []},
              "sensor": {"cube": {"side": 0.18, "center": list(CENTER), "n_points": 300, "sample_points": 2048,
                                  "max_wrist_distance": 0.2, "seed": 0, "workers": 1},
                         "sphere": {"radius": 0.025, "k": 32}},
              "predict": {"threads": 1}, "fit_mano": {"iterations": 2, "penetration_steps": 1, "workers": 1},
              "size_benchmark": {"objects": ["mug"], "scales": [1.5], "large": [], "takes": 1, "methods": [],
                                 "workers": 1}}
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    from stages import size_benchmark

    run_stages(root, size_benchmark)
    return root, local


def test_the_stage_makes_the_scaled_object_and_takes_that_touch_it(ran, open_hand):
    root, _ = ran
    work = root / "data" / "size_benchmark"
    mesh = read_mesh(work / "objects" / "meshes" / "mugx1p5.ply")
    can = {o.name: o.mesh for o in primitive_objects()}["cylinder_can"]
    np.testing.assert_allclose(mesh.extents, 1.5 * can.extents, rtol=2.5e-7)   # float32 PLY
    records = list(iter_grab(work / "mocap", sides=("right",)))
    assert [r.object_name for r in records] == ["mugx1p5"]
    r = records[0]
    model = model_with_template(open_hand, r.hand_template, side="right")
    with torch.no_grad():
        verts = model(*(torch.as_tensor(x, dtype=torch.float64) for x in (r.global_orient, r.hand_pose)), None,
                      torch.as_tensor(r.transl, dtype=torch.float64)).vertices.numpy()
    # the hand's closest approach to the moving object's surface, over the take (every 8th frame)
    local = np.einsum("tvi,tij->tvj", verts - r.object_translation[:, None], r.object_rotation)  # object frame
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    distance = scene.compute_distance(o3d.core.Tensor(local.reshape(-1, 3).astype(np.float32))).numpy()
    closest = distance.reshape(len(local), -1).min(1)                  # (T,) hand vertex nearest the surface
    assert closest.min() < 0.003, closest.min()
    assert (closest < 0.005).sum() >= 30, (closest < 0.005).sum()      # held at the surface a second or more


def test_the_stage_scores_gears_per_group_as_the_evaluate_stage_does(ran, open_hand_path):
    root, _ = ran
    work = root / "data" / "size_benchmark"
    out = json.loads((root / "metrics" / "size_benchmark.json").read_text())
    assert [k for k in out if k.startswith("x") or k == "large"] == ["x1p5"]
    group = out["x1p5"]
    assert group["objects"] == {"mugx1p5": "mug"} and group["sequences"] >= 1
    assert set(group["full"]) == {"mpjpe_mm", "mpjpe20_mm", "pd_mm", "iv_cm3", "ciou_pct", "ciou_frames"}
    assert out["takes"] == {"planned": 1, "written": 1, "frames_120fps": out["takes"]["frames_120fps"]}
    # the same numbers from the work folder's fits through the evaluate stage's scoring
    scores = score_split(read_hand_model(open_hand_path), work / "frames", [work / "fits" / "full.parquet"], "train",
                         variants=("full",))
    again = summary(scores)
    assert again["full"] == group["full"] and again["frames"] == group["frames"]
    # the stand-in initializer's hand is the fit's target: the fitted joints follow it within millimetres
    assert out["fit_error_mm"]["full"] < 3.0
    seg = pd.read_parquet(work / "scores.parquet")
    assert list(seg["variant"].unique()) == ["full"] and (seg["object"] == "mugx1p5").all()
