"""The predict -> fit_mano -> evaluate -> render stages on tiny caches (one object relabelled as the
test split, one segment of the other as val) with saved known-output networks whose files
record the caches' settings."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import torch
import yaml

from model.inference_params import FitParams
from model.fit_mano import template_betas
from model.model_io import save_model
from model.predictions import fit_split, mean_train_pose, read_variant_table, read_segment, split_sequences
from model.scoring import ground_truth_hand, score_split, summary
from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.data.sensor_cache import CubeParams, build_cube
from pipeline.hand.layer import HandModel, load_hand_model
from pipeline.hand.model_file import read_hand_model
from tests.oracle_models import oracle_init_net, oracle_inputs, zero_disp_net
from tests.stage_runs import run_stages

TEST_OBJECT = "box_flat"


@pytest.fixture(scope="module")
def project(tmp_path_factory, tiny_mocap, open_hand, open_hand_path):
    root = tmp_path_factory.mktemp("project")
    data = root / "data"
    build_frames({str(tiny_mocap): "mocap"}, open_hand_path, data / "frames", FrameParams(), workers=1)
    seqs = pd.read_parquet(data / "frames" / "sequences.parquet")
    seqs.loc[seqs["object"] == TEST_OBJECT, "split"] = "test"          # a held-out object for the test
    # and a segment of the other object as val (it stays in that object's partition file)
    seqs.loc[seqs.index[seqs["object"] != TEST_OBJECT][0], "split"] = "val"
    seqs.to_parquet(data / "frames" / "sequences.parquet", index=False)
    build_cube(data / "frames", data / "cube", CubeParams(center=(-0.08, -0.01, 0.02), n_points=300, sample_points=2048, workers=1))
    hand = HandModel(open_hand)
    local = (zero_disp_net(hand).template_joints.numpy() * 0.95)          # a slightly smaller flat hand
    init, disp = oracle_init_net(local), zero_disp_net(hand)
    save_model(init, root / "models" / "init.pt",
               oracle_inputs(init, open_hand_path, sample_points=2048, center=(-0.08, -0.01, 0.02), cube_points=64))
    save_model(disp, root / "models" / "disp.pt", oracle_inputs(disp, open_hand_path, sample_points=2048, sphere_k=32))
    params = {"hand": {"model_path": str(open_hand_path)},
              "sensor": {"cube": {"sample_points": 2048, "center": [-0.08, -0.01, 0.02]}, "sphere": {"radius": 0.025, "k": 32}},
              "predict": {"splits": ["test", "val"]},
              "fit_mano": {"iterations": 2, "workers": 2},
              "evaluate": {"methods": [], "splits": ["val", "test"], "workers": 2, "given_shape": False},
              "render": {"splits": ["val", "test"], "sequences": 1, "frames": 1, "workers": 2,
                         "video_splits": ["val", "test"]}}
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    return root, local


@pytest.fixture(scope="module")
def ran(project):
    root, local = project
    from stages import evaluate, fit_mano, predict, render

    run_stages(root, predict, fit_mano, evaluate, render)
    return root, local


def test_predictions_are_the_networks_joints_in_the_world(ran, open_hand):
    root, local = ran
    frames = root / "data" / "frames"
    preds = read_variant_table(root / "data" / "predictions" / "test.parquet", "predictions")
    seqs = split_sequences(frames, "test")
    assert len(seqs) >= 1 and set(preds["variant"]) == {"full", "init_only"}
    assert sorted(preds["sequence"].unique()) == sorted(seqs["sequence"])
    metrics = json.loads((root / "metrics" / "predict.json").read_text())
    errors = []
    for _, seq in seqs.iterrows():
        seg = read_segment(frames, seq)
        expected = np.einsum("tij,kj->tki", seg.scene.wrist_rot, local) + seg.scene.wrist_pos[:, None]
        for variant in ("full", "init_only"):   # the displacement network adds exactly 0
            got = preds.set_index(["variant", "sequence"]).loc[(variant, seg.name), "joints"].reshape(-1, 21, 3)
            np.testing.assert_allclose(got, expected, atol=2e-6)
        errors.append(np.linalg.norm(local - seg.joints_local, axis=-1).mean(1))
    assert metrics["test"]["network_mpjpe_mm"]["full"] == pytest.approx(np.concatenate(errors).mean() * 1e3, abs=2e-3)


def test_fits_and_baseline(ran, open_hand):
    root, _ = ran
    frames = root / "data" / "frames"
    fits = read_variant_table(root / "data" / "fits" / "test.parquet", "fits").set_index(["variant", "sequence"])
    seqs = read_variant_table(root / "data" / "predictions" / "test.parquet", "predictions")
    # the mean pose of the train partition files, read whole (the frames stage writes one split per
    # file; here the relabelled val segment shares its file with train segments)
    index = pd.read_parquet(frames / "sequences.parquet")
    train_files = set(index.loc[index["split"] == "train", "file"])
    train = [read_segment(frames, s).hand_pose for _, s in index.iterrows() if s["file"] in train_files]
    mean_pose = np.concatenate(train).mean(0)
    for _, seq in split_sequences(frames, "test").iterrows():
        seg = read_segment(frames, seq)
        base = fits.loc[("baseline", seg.name)]
        np.testing.assert_allclose(base["joints"].reshape(-1, 21, 3)[:, 0], seg.scene.wrist_pos, atol=2e-6)
        np.testing.assert_allclose(base["hand_pose"], np.tile(mean_pose, (len(seg.traj), 1)), atol=1e-6)
        np.testing.assert_allclose(base["global_orient"], seg.global_orient, atol=1e-6)
        # not given the shape (this project's evaluate.given_shape): the baseline has the zero shape
        assert not np.any(fits.loc[("baseline", seg.name), "betas"])
        # the full fit follows its target joints
        target = seqs.set_index(["variant", "sequence"]).loc[("full", seg.name), "joints"]
        fit_err = np.linalg.norm((fits.loc[("full", seg.name), "joints"] - target).reshape(-1, 21, 3), axis=-1)
        assert fit_err.mean() < 3e-3, fit_err.mean()
    assert len(seqs) == 2 * len(split_sequences(frames, "test"))


def test_eval_json_layout_and_known_values(ran, open_hand):
    root, _ = ran
    frames = root / "data" / "frames"
    scored = json.loads((root / "metrics" / "eval.json").read_text())
    assert list(scored) == ["val", "test"]                      # both held-out splits, keyed by split
    assert scored["test"]["given_shape"] is False
    out, val = scored["test"], scored["val"]
    assert set(val["per_object"]) == set(split_sequences(frames, "val")["object"])
    assert val["frames"] == int(split_sequences(frames, "val")["frames"].sum())
    assert set(val["full"]) == set(out["full"])
    keys = {"mpjpe_mm", "mpjpe20_mm", "pd_mm", "iv_cm3", "ciou_pct"}
    for variant in ("full", "init_only", "baseline"):
        assert set(out[variant]) == keys | {"ciou_frames"}
        # one C-IoU frame set for every variant: the ground truth's contact frames
        assert out[variant]["ciou_frames"] == out["ciou_frames"]["count"]
    assert out["ciou_frames"]["set"] == "ground-truth contact frames" and out["ciou_frames"]["count"] > 0
    assert set(out["per_object"]) == {TEST_OBJECT}
    assert set(out["per_object"][TEST_OBJECT]) == {"full", "init_only", "baseline"}
    assert out["full"] == out["init_only"]              # zero displacement: the same joints, the same fit
    for k in keys:                                      # ... so the paired difference is exactly 0
        assert out["full_minus_init_only"][k] in (None, {"diff": 0.0, "ci95": [0.0, 0.0]}), out["full_minus_init_only"]
    # the baseline's MPJPE, recomputed from its joints and the ground truth
    fits = read_variant_table(root / "data" / "fits" / "test.parquet", "fits").set_index(["variant", "sequence"])
    hand_data = read_hand_model(yaml.safe_load((root / "params.yaml").read_text())["hand"]["model_path"])
    errs = []
    for _, seq in split_sequences(frames, "test").iterrows():
        seg = read_segment(frames, seq)
        _, gt_j = ground_truth_hand(hand_data, seq["hand_template"], seg.global_orient, seg.hand_pose, seg.transl)
        errs.append(np.linalg.norm(fits.loc[("baseline", seg.name), "joints"].reshape(-1, 21, 3) - gt_j, axis=-1))
    assert out["baseline"]["mpjpe_mm"] == pytest.approx(np.concatenate(errs).mean() * 1e3, abs=1e-3)
    # the baseline's wrist is placed exactly: MPJPE-20 is the 21-joint sum over 20 joints
    assert out["baseline"]["mpjpe20_mm"] == pytest.approx(np.concatenate(errs)[:, 1:].mean() * 1e3, abs=1e-3)
    assert out["baseline"]["mpjpe20_mm"] == pytest.approx(out["baseline"]["mpjpe_mm"] * 21 / 20, abs=2e-3)
    assert out["frames"] == sum(len(e) for e in errs)
    assert [len(list((root / "plots" / "predict" / s).glob("*.png"))) for s in ("val", "test")] == [1, 1]


def test_the_render_stage_writes_a_video_of_each_drawn_segment_that_decodes(ran):
    import imageio.v2 as imageio

    root, _ = ran
    frames = root / "data" / "frames"
    for split in ("val", "test"):
        videos = sorted((root / "plots" / "predict" / split).glob("*.mp4"))
        first = split_sequences(frames, split).iloc[0]
        assert [v.name for v in videos] == [first["sequence"].replace("/", "_") + ".mp4"]
        reader = imageio.get_reader(videos[0])
        try:
            assert reader.count_frames() == int(first["frames"])      # every frame of the segment, at 30 fps
            assert reader.get_meta_data()["fps"] == pytest.approx(30.0)
            image = reader.get_data(int(first["frames"]) // 2)
        finally:
            reader.close()
        third = image.shape[1] // 3                                 # ground truth | full | init_only
        for panel in (image[:, :third], image[:, third:2 * third], image[:, 2 * third:]):
            drawn = (panel < 240).any(-1).mean()                    # not the white background
            assert 0.01 < drawn < 0.9, drawn


def test_worker_processes_give_the_serial_fits_and_scores(ran, open_hand_path, tmp_path):
    """The stages ran with 2 worker processes; one process gives the same numbers."""
    root, _ = ran
    frames, fits_path = root / "data" / "frames", root / "data" / "fits" / "test.parquet"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)                 # as the stage's workers (fit_mano.threads)
    try:
        fit_split(load_hand_model(open_hand_path), frames, root / "data" / "predictions" / "test.parquet", "test",
                  mean_train_pose(frames), tmp_path / "serial.parquet", FitParams(iterations=2), workers=1)
        scores = score_split(read_hand_model(open_hand_path), frames, fits_path, "test", workers=1)
    finally:
        torch.set_num_threads(threads)
    serial, parallel = (read_variant_table(p, "fits") for p in (tmp_path / "serial.parquet", fits_path))
    assert list(serial["sequence"]) == list(parallel["sequence"]) and list(serial["variant"]) == list(parallel["variant"])
    for col in ("global_orient", "hand_pose", "transl", "betas", "joints"):
        for a, b in zip(serial[col], parallel[col]):
            np.testing.assert_array_equal(a, b)
    out = json.loads((root / "metrics" / "eval.json").read_text())["test"]
    assert list(scores["sequence"]) == [n for n in split_sequences(frames, "test")["sequence"] for _ in range(3)]
    assert {v: summary(scores)[v] for v in ("full", "init_only", "baseline")} == \
        {v: out[v] for v in ("full", "init_only", "baseline")}


def test_given_the_shape_every_fit_and_the_baseline_hold_the_segments_true_one(ran, open_hand, tmp_path):
    """evaluate.given_shape: the fit_mano stage holds every variant's fit at the segment's
    template shape and builds the baseline with it."""
    from stages import fit_mano

    root, _ = ran
    for d in ("frames", "predictions"):
        (tmp_path / "data").mkdir(exist_ok=True)
        (tmp_path / "data" / d).symlink_to(root / "data" / d)
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["evaluate"]["given_shape"] = True
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    run_stages(tmp_path, fit_mano)
    frames = root / "data" / "frames"
    shaped = read_variant_table(tmp_path / "data" / "fits" / "test.parquet", "fits").set_index(["variant", "sequence"])
    free = read_variant_table(root / "data" / "fits" / "test.parquet", "fits").set_index(["variant", "sequence"])
    hand = HandModel(open_hand)
    for _, seq in split_sequences(frames, "test").iterrows():
        seg = read_segment(frames, seq)
        betas = np.tile(template_betas(hand, seq["hand_template"]), (len(seg.traj), 1))
        assert np.abs(betas).max() > 0.1                      # a subject unlike the zero shape
        for variant in ("full", "init_only", "baseline"):
            np.testing.assert_allclose(shaped.loc[(variant, seg.name), "betas"].reshape(betas.shape), betas, atol=1e-6)
        # the baseline: the same pose and wrist as without the shape, on the subject's hand
        np.testing.assert_array_equal(shaped.loc[("baseline", seg.name), "hand_pose"],
                                      free.loc[("baseline", seg.name), "hand_pose"])
        np.testing.assert_allclose(shaped.loc[("baseline", seg.name), "joints"].reshape(-1, 21, 3)[:, 0],
                                   seg.scene.wrist_pos, atol=2e-6)
        assert not np.allclose(shaped.loc[("baseline", seg.name), "joints"], free.loc[("baseline", seg.name), "joints"])
