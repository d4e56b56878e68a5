"""The real-motion stages end to end in a tiny project (stages/real_mocap.py, stages/real_benchmark.py,
model/real_benchmark.py): three real takes (a val, a test and a train object) converted, then
scored with stand-in GEARS networks; the truth scores itself exactly, every reference is there,
and a bad take stops the conversion with one line naming it (or is skipped and listed)."""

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
import torch
import yaml

from model.model_io import save_model
from model.fit_mano import template_betas
from model.real_benchmark import ratio_bootstrap
from model.scoring import METRIC_KEYS
from pipeline.data.frames import FrameParams
from pipeline.data.feature_cache import column_array, read_row_group
from pipeline.data.frames_build import build_frames
from pipeline.data.myodm.takes import myodm_data_dir
from pipeline.data.objects import grab_objects, write_library
from pipeline.hand.layer import HandModel
from pipeline.hand.lbs import blend_shapes
from tests.oracle_models import oracle_init_net, oracle_inputs, zero_disp_net

ROOT = Path(__file__).resolve().parents[1]
CENTER = (-0.08, -0.01, 0.02)
TAKES = ["apple_lift", "cylindersmall_lift", "toothpaste_lift"]   # the shortest of a val, a train and a test object


def _params(open_hand_path, **real):
    return {"hand": {"model_path": str(open_hand_path)},
            "frames": {"fps": 30, "workers": 1, "obman_roots": [], "min_frames": 20},
            "sensor": {"cube": {"side": 0.18, "center": list(CENTER), "n_points": 300, "sample_points": 2048,
                                "max_wrist_distance": 0.2, "seed": 0, "workers": 1},
                       "sphere": {"radius": 0.025, "k": 32}},
            "predict": {"threads": 1}, "fit_mano": {"iterations": 2, "penetration_steps": 1, "workers": 1},
            "real_mocap": {"takes": TAKES, "fit_iterations": 3, "repair_steps": 2, "workers": 1, **real},
            "real_benchmark": {"methods": [], "workers": 1}}


def _run(root: Path, module: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", module], cwd=root, env=env, capture_output=True, text=True)


@pytest.fixture(scope="module")
def project(tmp_path_factory, open_hand, open_hand_path, tiny_mocap):
    """A project with the three takes' objects as its library, a synthetic frames cache for
    the mean training pose (tiny_mocap's), and stand-in networks (a fixed, slightly small flat
    hand; no displacement)."""
    root = tmp_path_factory.mktemp("real_project")
    write_library(grab_objects(["apple", "cylindersmall", "toothpaste"]), root / "data" / "objects", 2048, 0)
    build_frames({str(tiny_mocap): "mocap"}, open_hand_path, root / "data" / "frames", FrameParams(), 1)
    hand = HandModel(open_hand)
    local = zero_disp_net(hand).template_joints.numpy() * 0.95
    init, disp = oracle_init_net(local), zero_disp_net(hand)
    save_model(init, root / "models" / "init.pt",
               oracle_inputs(init, open_hand_path, sample_points=2048, center=CENTER, cube_points=64))
    save_model(disp, root / "models" / "disp.pt", oracle_inputs(disp, open_hand_path, sample_points=2048, sphere_k=32))
    (root / "params.yaml").write_text(yaml.safe_dump(_params(open_hand_path)))
    for module in ("stages.real_mocap", "stages.real_benchmark"):
        done = _run(root, module)
        assert done.returncode == 0, done.stderr[-3000:]
    return root


def test_the_conversion_writes_every_take_with_its_report(project):
    manifest = pd.read_parquet(project / "data" / "real_mocap" / "manifest.parquet")
    assert list(manifest["take"]) == TAKES and list(manifest["split"]) == ["val", "train", "test"]
    assert (manifest["frames"] == np.floor((manifest["frames_in"] - 1) * 30 / 50 + 1e-9) + 1).all()
    metrics = json.loads((project / "metrics" / "real_mocap.json").read_text())
    assert metrics["takes"] == 3 and metrics["skipped"] == []
    assert metrics["pd_mm"]["repaired"] < metrics["pd_mm"]["fit"]
    assert metrics["residual_mm"]["fit"] < 5.0          # the hand fits the MyoHand's joints to a few mm
    assert sorted(p.name for p in (project / "data" / "real_mocap" / "grab" / "s_myo").iterdir()) == \
        [f"{t}.npz" for t in TAKES]


def test_the_benchmark_scores_every_reference_and_the_truth_exactly(project):
    out = json.loads((project / "metrics" / "real_benchmark.json").read_text())
    for split in ("val", "test"):
        res = out[split]["with_shape"]
        for variant in ("full", "init_only", "baseline", "real_mean", "truth"):
            assert set(METRIC_KEYS) <= set(res[variant]), (split, variant)
        plain = out[split]               # not given the shape: GEARS and the mean pose only
        assert {"full", "init_only", "baseline", "truth"} <= set(plain) and "real_mean" not in plain
        assert res["truth"]["mpjpe_mm"] < 0.01 and res["truth"]["ciou_pct"] == 100.0   # the truth is what was written
        assert res["full"]["mpjpe_mm"] > 5.0               # the stand-in flat hand is not the people's grasp
        ratio = res["full_over"]["baseline"]
        assert ratio["ratio"] == pytest.approx(res["full"]["mpjpe_mm"] / res["baseline"]["mpjpe_mm"], rel=1e-3)
        assert len(res["where"]["full"]["per_joint_mm"]) == 21
        phases = res["where"]["full"]["phase_mm"]
        assert phases["contact_frames"] + phases["free_frames"] == res["frames"]
    assert out["segments"]["train"]["segments"] == 1    # cylindersmall_lift: the real train takes' mean joints
    for split in ("val", "test"):                       # with the take's shape given, the truth is still exact and
        shaped, plain = out[split]["with_shape"], out[split]   # the mean pose is another hand (the MyoHand's size)
        assert shaped["truth"]["mpjpe_mm"] < 0.01
        assert shaped["baseline"]["mpjpe_mm"] != plain["baseline"]["mpjpe_mm"]
    rows = {r["statistic"]: r for r in out["grasps"]["rows"]}
    assert {"touch_thumb_pct", "aperture_ratio", "object_in_wrist_mm", "tip_distance_contact_mm"} <= set(rows)
    assert all(r["distance"] is None or r["distance"] >= 0 for r in rows.values())
    assert (project / "plots" / "real_benchmark" / "grasps.png").stat().st_size > 10_000


def test_a_bad_take_stops_the_conversion_in_one_line_or_is_skipped(project, tmp_path, open_hand_path):
    takes = tmp_path / "takes"
    takes.mkdir()
    shutil.copy(myodm_data_dir() / "MyoHand_cylindersmall_lift.npz", takes)
    (takes / "MyoHand_mug_lift.npz").write_bytes(b"not a zip")
    work = tmp_path / "proj"
    (work / "data").mkdir(parents=True)
    (work / "data" / "objects").symlink_to(project / "data" / "objects")
    (work / "params.yaml").write_text(yaml.safe_dump(_params(open_hand_path, source="folder", root=str(takes),
                                                             takes=["cylindersmall_lift", "mug_lift"])))
    done = _run(work, "stages.real_mocap")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith("stages.real_mocap: error:") and "MyoHand_mug_lift.npz: unreadable take" in lines[-1]
    assert "Traceback" not in done.stderr and not (work / "data" / "real_mocap").exists()
    (work / "params.yaml").write_text(yaml.safe_dump(_params(open_hand_path, source="folder", root=str(takes),
                                                             takes=["cylindersmall_lift", "mug_lift"], skip_bad=True)))
    done = _run(work, "stages.real_mocap")
    assert done.returncode == 0, done.stderr[-2000:]
    metrics = json.loads((work / "metrics" / "real_mocap.json").read_text())
    assert metrics["takes"] == 1 and len(metrics["skipped"]) == 1 and "MyoHand_mug_lift.npz" in metrics["skipped"][0]


def test_real_takes_join_the_frames_as_train_segments_only(project, tiny_mocap, open_hand_path, tmp_path):
    """frames.real_roots: the real takes' train-object segments join the train split (origin real); the val and test
    objects' takes stay out, and the synthetic segments are the very same with or without them."""
    params = FrameParams(min_frames=20)
    plain = build_frames({str(tiny_mocap): "mocap"}, open_hand_path, tmp_path / "plain", params, 1)
    mixed = build_frames({str(tiny_mocap): "mocap", str(project / "data" / "real_mocap"): "real"}, open_hand_path,
                         tmp_path / "mixed", params, 1, train_only=("real",))
    real = mixed[mixed["origin"] == "real"]
    assert set(real["object"]) == {"cylindersmall"} and set(real["split"]) == {"train"} and len(real) >= 1
    cols = ["sequence", "object", "split", "start", "frames"]
    assert mixed.loc[mixed["origin"] == "mocap", cols].reset_index(drop=True).equals(plain[cols])
    synthetic = mixed[mixed["origin"] == "mocap"].reset_index(drop=True)
    for (_, a), (_, b) in zip(plain.iterrows(), synthetic.iterrows()):   # the synthetic segments' frames, exactly
        ja, jb = (column_array(read_row_group(tmp_path / part / seq["file"], int(seq["row_group"]), ["joints_local"]),
                               "joints_local") for part, seq in (("plain", a), ("mixed", b)))
        assert np.array_equal(ja, jb)
    empty = tmp_path / "empty_real"
    (empty / "grab").mkdir(parents=True)          # a conversion that kept no take: the synthetic frames alone
    alone = build_frames({str(tiny_mocap): "mocap", str(empty): "real"}, open_hand_path, tmp_path / "alone",
                         params, 1, train_only=("real",))
    assert alone[cols].equals(plain[cols])
    with pytest.raises(FileNotFoundError, match="no sequences"):
        build_frames({str(tiny_mocap): "mocap", str(empty): "obman"}, open_hand_path, tmp_path / "x", params, 1)


def test_template_betas_recover_a_shape_exactly(open_hand):
    hand = HandModel(open_hand, dtype=torch.float64)
    betas = torch.tensor([-0.85, -1.4, 0.2, 0.5, 0, 0, 0.3, 0, 0, -0.1], dtype=torch.float64)
    template = hand.v_template + blend_shapes(betas[None], hand.shapedirs)[0]
    np.testing.assert_allclose(template_betas(hand, template.numpy()), betas.numpy(), atol=1e-9)


def test_ratio_bootstrap_of_a_constant_ratio_is_that_ratio_with_no_spread():
    def row(variant, seq, values):
        v = np.asarray(values, float)
        return {"variant": variant, "sequence": seq, "object": "o", "frames": len(v),
                **{f"{k}_per_frame": v for k in METRIC_KEYS}, **{k: v.mean() for k in METRIC_KEYS}}
    scores = pd.DataFrame([row("full", "a", [1, 2]), row("baseline", "a", [2, 4]),
                           row("full", "b", [3.0]), row("baseline", "b", [6.0])])
    assert ratio_bootstrap(scores, "full", "baseline") == {"ratio": 0.5, "ci95": [0.5, 0.5]}


def test_the_report_shows_every_row_its_interval_and_the_ratios(project):
    from model.report_tables import real_section
    out = json.loads((project / "metrics" / "real_benchmark.json").read_text())
    text = "\n".join(real_section(out))
    assert text.index("### Real motion (test") < text.index("### Real motion (val")
    # the shape given first (every method), then GEARS and the mean pose without it
    assert text.index("### Real motion (test") < text.index("#### Real motion (test), not given the shape")
    for part in (out["test"]["with_shape"], out["test"]):
        assert f"| {part['full']['mpjpe_mm']:.2f} |" in text
    conv = out["conversion"]
    assert set(conv) == {"val", "test", "train", "all"} and conv["all"]["takes"] == 3
    assert f"| all | 3 | {conv['all']['frames']} |" in text
    for label in ("GEARS initializer only", "mean training pose at the wrist", "real train takes' mean joints",
                  "the repaired truth itself"):
        assert label in text
    full, base = out["test"]["full"]["mpjpe_mm"], out["test"]["baseline"]["mpjpe_mm"]
    diff = out["test"]["minus_full"]["baseline"]["mpjpe_mm"]
    assert f"| {full:.2f} |" in text and f"{diff['diff']:+.2f} [{diff['ci95'][0]:+.2f}, {diff['ci95'][1]:+.2f}]" in text
    assert f"{out['test']['full_over']['baseline']['ratio']:.3f}" in text and base > 0


def _segment(contact, touch_index=True):
    """A hand-made segment_grasp result: F frames, the given contact flags, the index pad touching
    in every contact frame (and nothing else), tips 1 cm away in contact and 10 cm before."""
    contact = np.asarray(contact, bool)
    f = len(contact)
    touch = np.zeros((f, 5), bool)
    touch[:, 1] = contact & touch_index
    tip = np.where(contact[:, None], 0.01, 0.1) * np.ones((f, 5))
    return {"contact": contact, "touch": touch, "object_in_wrist": np.tile([-0.1, -0.05, 0.0], (f, 1)),
            "joints_local": np.zeros((f, 21, 3)), "flexion": np.ones((f, 5)), "tip_d": tip,
            "joint_d": np.repeat(tip[:, :1], 21, 1), "first_contact": int(np.argmax(contact)) if contact.any() else -1,
            "aperture_ratio": 0.5}


def test_grasp_statistics_count_contact_frames_and_phases_as_defined():
    from model.grasp_statistics import grasp_statistics
    stats = grasp_statistics([_segment([0, 0, 1, 1]), _segment([0, 1, 0])])
    assert stats["touch_index_pct"].tolist() == [100.0, 100.0, 100.0] and stats["touch_thumb_pct"].sum() == 0
    assert stats["fingers_touching"].tolist() == [1.0, 1.0, 1.0]
    np.testing.assert_allclose(stats["tip_distance_approach_mm"], [100.0] * 3)   # frames before each first contact
    np.testing.assert_allclose(stats["tip_distance_contact_mm"], [10.0] * 3)
    np.testing.assert_allclose(stats["object_in_wrist_mm"].mean(0), [-100.0, -50.0, 0.0])
    assert stats["contact_frame_pct"].mean() == pytest.approx(300 / 7)


def test_compare_gives_the_shift_between_two_samples_as_their_distance():
    from model.grasp_statistics import compare
    a = {"x": np.array([1.0, 2.0, 3.0]), "v": np.zeros((2, 6))}
    b = {"x": np.array([3.0, 4.0, 5.0]), "v": np.array([[3.0, 4.0, 0.0, 0.0, 0.0, 0.0]] * 2)}
    table = compare(a, b).set_index("statistic")
    assert table.loc["x", "distance"] == pytest.approx(2.0) and table.loc["x", "b"] == pytest.approx(4.0)
    assert table.loc["v", "distance"] == pytest.approx(2.5)   # |(3,4,0)| = 5 for the first point, 0 for the second
