"""The training stages on a tiny cache: train_init -> init_joints (each train_mode) -> sphere
-> train_disp, run through the stage modules in a scratch project; and the noise model's
statistics against exact and analytic values."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from model.dataset import WindowDataset
from model.disp_net import template_joints
from model.init_joints import (InitJointsParams, NoiseModel, add_noise, ar1_noise, calibrate_noise, ground_truth,
                               kfold_groups, predict_segment, residual_moments, scale_error)
from model.model_inputs import TRAJECTORY_FEATURE, CubeInputs, file_sha256
from model.model_io import load_model
from model.training import DispTrainParams, InitTrainParams, train_disp_net, train_init_net
from pipeline.data.feature_cache import (check_schema, column_array, read_object_samples, read_row_group,
                                         read_sequences)
from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.data.sensor_cache import (CubeParams, SphereParams, build_cube, build_sphere, joint_frames,
                                        unpack_sphere)
from pipeline.geometry.mirror import MIRROR
from pipeline.geometry.sensors import points_in_frame
from pipeline.hand.layer import HandModel
from pipeline.params import dataclass_params, load_params

TINY_TRAIN = dict(profile="default", epochs=2, batch_size=4, lr=0.002, t0=2, cube_points=64, stride=30, threads=1)
TINY_DISP = dict(epochs=2, batch_size=4, lr=0.002, t0=2, threads=1)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny_caches(tmp_path_factory, tiny_mocap, open_hand_path):
    """frames + cube caches of the tiny MoCap; one segment relabelled val."""
    out = tmp_path_factory.mktemp("train_caches")
    build_frames({str(tiny_mocap): "mocap"}, open_hand_path, out / "frames", FrameParams(), workers=1)
    seqs = read_sequences(out / "frames")
    # the first segment of the object with the most is relabelled val (the noise is calibrated on
    # it); both objects keep train segments, so k-fold has two folds to deal
    counts = seqs["object"].value_counts()
    most = sorted(counts.index[counts == counts.max()])[0]
    seqs.loc[seqs.index[seqs["object"] == most][0], "split"] = "val"
    assert seqs.loc[seqs["split"] == "train", "object"].nunique() == 2, seqs[["object", "split"]]
    seqs.to_parquet(out / "frames" / "sequences.parquet", index=False)
    build_cube(out / "frames", out / "cube", CubeParams(center=(-0.08, -0.01, 0.02), n_points=200, sample_points=2048,
                                                        workers=1))
    return out


def _project(root, caches, hand_path, **sections):
    """A scratch project: data/ with the caches and the hand, params.yaml with tiny training."""
    (root / "data" / "hand").mkdir(parents=True)
    shutil.copy(hand_path, root / "data" / "hand" / "open_hand_right.pkl")
    for name in ("frames", "cube"):
        shutil.copytree(caches / name, root / "data" / name)
    params = load_params(Path(__file__).resolve().parents[1] / "params.yaml")
    params["train_init"].update(TINY_TRAIN)
    params["train_disp"].update(TINY_DISP)
    params["sensor"]["sphere"].update(workers=1)
    for name, values in sections.items():
        params[name].update(values)
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def _run(stage: str) -> None:
    module = __import__(f"stages.{stage}", fromlist=["main"])
    assert module.main() == 0


def _digest(folder):
    h = hashlib.sha256()
    for f in sorted(folder.rglob("*.parquet")):
        h.update(f.relative_to(folder).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _stored_joints(init_dir, frames_dir):
    """sequence -> stored init joints (T,21,3), checking the rows line up with the frames."""
    seqs = read_sequences(frames_dir)
    out = {}
    for file, group in seqs.groupby("file"):
        check_schema(init_dir / file, "init_joints")
        frames, init = pq.ParquetFile(frames_dir / file), pq.ParquetFile(init_dir / file)
        assert init.metadata.num_row_groups == frames.metadata.num_row_groups == len(group)
        for _, seq in group.iterrows():
            f = frames.read_row_group(int(seq["row_group"]), columns=["sequence", "frame"])
            t = init.read_row_group(int(seq["row_group"]))
            assert t.column("sequence").to_pylist() == f.column("sequence").to_pylist() == [seq["sequence"]] * len(f)
            assert t.column("frame").to_pylist() == f.column("frame").to_pylist()
            out[seq["sequence"]] = column_array(t, "init_joints").reshape(-1, 21, 3)
    return out


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_caches, open_hand_path):
    """All four stages (train_mode noise) in a scratch project."""
    root = tmp_path_factory.mktemp("project")
    _project(root, tiny_caches, open_hand_path, init_joints={"train_mode": "noise"})
    mp = pytest.MonkeyPatch()
    mp.chdir(root)
    try:
        for stage in ("train_init", "init_joints", "sphere", "train_disp"):
            _run(stage)
    finally:
        mp.undo()
    return root


def _hand(root):
    from pipeline.hand.layer import load_hand_model
    return load_hand_model(root / "data/hand/open_hand_right.pkl")


def _plain_predictions(root):
    """The initializer's joints of every train and val segment, fed each segment's shape
    when it reads one (as the init_joints stage feeds it)."""
    model = load_model(root / "models/init.pt").net
    ds = WindowDataset(root / "data/frames", root / "data/cube", ("train", "val"), cube_points=TINY_TRAIN["cube_points"],
                       hand=_hand(root) if model.shape_dim else None)
    return ds, {s: predict_segment(model, ds, i, 512) for i, s in enumerate(ds.sequences["sequence"])}


def test_the_stages_write_models_logs_and_metrics(trained, open_hand_path):
    for name in ("init", "disp"):
        model = load_model(trained / f"models/{name}.pt").net
        assert not model.training
    # the model files record what they were trained on: the caches' settings and the hand
    params = load_params(trained / "params.yaml")
    init, disp = (load_model(trained / f"models/{name}.pt").inputs for name in ("init", "disp"))
    hand = file_sha256(trained / "data/hand/open_hand_right.pkl")
    assert init.hand_sha256 == disp.hand_sha256 == hand
    assert init.fps == disp.fps == FrameParams().fps
    assert (init.sample_points, init.sample_seed) == (disp.sample_points, disp.sample_seed) == (2048, 0)
    assert init.cube == CubeInputs(0.18, (-0.08, -0.01, 0.02), TINY_TRAIN["cube_points"], 0.2)
    assert init.trajectory_feature == TRAJECTORY_FEATURE and init.sphere_k is None
    assert (disp.sphere_radius, disp.sphere_k) == (params["sensor"]["sphere"]["radius"], params["sensor"]["sphere"]["k"])
    assert disp.cube is None
    assert (init.length_scale, disp.length_scale) == (0.1, 0.025)
    for stage in ("train_init", "train_disp"):
        summary = json.loads((trained / f"dvclive/{stage}/metrics.json").read_text())
        assert summary["step"] == TINY_TRAIN["epochs"] - 1 and summary["train"]["loss"] > 0
        curve = pd.read_csv(trained / f"dvclive/{stage}/plots/metrics/train/loss.tsv", sep="\t")
        assert list(curve["step"]) == list(range(TINY_TRAIN["epochs"]))
    disp = json.loads((trained / "metrics/train_disp.json").read_text())
    assert disp["val"]["init_mpjpe_mm"] > 0 and disp["val"]["refined_mpjpe_mm"] > 0
    metrics = json.loads((trained / "metrics/init_joints.json").read_text())
    assert metrics["train_mode"] == "noise" and metrics["noise_sigma_mm"] >= 0


def test_disp_checkpoint_of_another_loss_is_not_resumed(trained, tmp_path, open_hand):
    """The stage's checkpoint resumes under the same loss (nothing left to train) and is set
    aside under another one, or under another surface-term weight."""
    template = template_joints(HandModel(open_hand))
    params = load_params(trained / "params.yaml")["train_disp"]
    other_loss = "mse" if params["loss"] != "mse" else "distance"
    weight = params.get("surface_weight", 0.0)
    for name, change, resumed in (("same", {}, True), ("loss", {"loss": other_loss}, False),
                                  ("surface", {"surface_weight": weight + 0.5}, False)):
        run = tmp_path / name
        shutil.copytree(trained / "models/checkpoints/train_disp", run)
        cfg = dataclass_params(DispTrainParams, {**params, **change}, "train_disp")
        result = train_disp_net(trained / "data/frames", trained / "data/cube", trained / "data/sphere", template, cfg,
                                run, live_dir=tmp_path / f"live_{name}", progress=False)
        assert len(result.history) == TINY_DISP["epochs"]
        assert (run / "checkpoint.stale.pt").exists() is not resumed, name


def test_init_joints_line_up_with_the_frames_and_only_train_gets_noise(trained):
    stored = _stored_joints(trained / "data/init_joints", trained / "data/frames")
    ds, plain = _plain_predictions(trained)
    splits = dict(zip(ds.sequences["sequence"], ds.sequences["split"]))
    assert set(stored) == set(plain)
    gt = {s: ground_truth(ds, i) for i, s in enumerate(ds.sequences["sequence"])}
    train = [s for s in plain if splits[s] == "train"]
    val = [s for s in plain if splits[s] == "val"]
    assert len(val) == 1 and len(train) >= 2
    noise = calibrate_noise([plain[s] - gt[s] for s in train], [plain[s] - gt[s] for s in val])
    expected = {**plain, **add_noise({s: plain[s] for s in train}, noise, seed=0)}
    for name, joints in stored.items():
        np.testing.assert_allclose(joints, expected[name], atol=1e-6)
        if splits[name] == "val":
            np.testing.assert_array_equal(joints, plain[name])
    # chunked inference is the same per-frame network
    model = load_model(trained / "models/init.pt").net
    np.testing.assert_allclose(predict_segment(model, ds, 0, 7), plain[ds.sequences["sequence"][0]], atol=1e-6)


def test_sphere_points_lie_within_the_radius_of_the_init_joints(trained, open_hand):
    radius, k = 0.025, load_params(trained / "params.yaml")["sensor"]["sphere"]["k"]
    ds = WindowDataset(trained / "data/frames", trained / "data/cube", ("train", "val"),
                       sphere_dir=trained / "data/sphere", with_cube=False)
    stored = _stored_joints(trained / "data/init_joints", trained / "data/frames")
    template = template_joints(HandModel(open_hand))
    net = load_model(trained / "models/disp.pt").net
    valid_points = 0
    for i, name in enumerate(ds.sequences["sequence"]):
        item = ds.segment_item(i)
        assert "cube" not in item
        np.testing.assert_array_equal(item["init_joints"].numpy(), stored[name])
        mask = item["sphere_mask"]
        assert mask.shape[-1] == k
        dist = item["sphere"][..., :3].norm(dim=-1)          # each point in its joint's frame: origin = the joint
        assert (dist[mask] <= radius + 1e-5).all()
        assert (item["sphere"][~mask] == 0).all()
        valid_points += int(mask.sum())
        # the sensor frames are the network's own IK frames
        rot = net(item["init_joints"][None, :30], item["sphere"][None, :30], mask[None, :30]).global_rotations[0]
        cached = joint_frames(stored[name][:30].astype(np.float64), template.numpy().astype(np.float64))
        np.testing.assert_allclose(rot.numpy(), cached, atol=1e-4)
    assert valid_points > 0
    frames = int(ds.sequences["frames"].sum())
    size = sum(f.stat().st_size for f in (trained / "data/sphere").rglob("part-0.parquet"))
    assert size / frames < 21 * k * 2 + 1500     # at most 2 bytes per stored index, plus the joints and frames


def test_each_window_holds_the_sensor_points_of_its_own_frames(trained):
    """The dataset builds a segment's sensor points once and slices windows out of them: each
    window equals the points rebuilt from its own frames' cached indices alone."""
    frames_dir, cube_dir, sphere_dir = (trained / "data" / d for d in ("frames", "cube", "sphere"))
    ds = WindowDataset(frames_dir, cube_dir, ("train", "val"), window=20, stride=7, cube_points=48,
                       sphere_dir=sphere_dir)
    samples = read_object_samples(cube_dir / "objects.parquet")
    assert ds.sequences["mirrored"].any() and (~ds.sequences["mirrored"]).any()
    for item_no in np.linspace(0, len(ds) - 1, 12).astype(int):
        i, start = (int(v) for v in ds.windows[item_no])
        seq = ds.sequences.iloc[i]
        rows = slice(start, start + 20)
        frames = read_row_group(frames_dir / seq["file"], int(seq["row_group"]))
        get = lambda table, name, shape: column_array(table, name)[rows].reshape((20,) + shape)  # noqa: E731
        cube = read_row_group(cube_dir / seq["file"], int(seq["row_group"]))
        sphere = read_row_group(sphere_dir / seq["file"], int(seq["row_group"]))
        pts, nrm = (a.astype(np.float32) for a in samples[seq["object"]])
        if seq["mirrored"]:
            pts, nrm = pts * MIRROR.astype(np.float32), nrm * MIRROR.astype(np.float32)
        wrist_rot, wrist_pos = get(frames, "wrist_rot", (3, 3)), get(frames, "wrist_pos", (3,))
        obj_rot, obj_t = get(frames, "object_rot", (3, 3)), get(frames, "object_transl", (3,))
        valid = cube.column("cube_valid").to_numpy(zero_copy_only=False)[rows]
        cube_idx = np.where(valid[:, None], column_array(cube, "cube_idx", np.int32)[rows, :48], -1)
        sphere_idx = unpack_sphere(sphere, ds.sphere_k)[0][rows].astype(np.int32)
        sj, sr = get(sphere, "sensor_joints", (21, 3)), get(sphere, "sensor_rot", (21, 3, 3))
        item = ds[int(item_no)]
        np.testing.assert_array_equal(item["cube"].numpy(),
                                      points_in_frame(pts, nrm, cube_idx, obj_rot, obj_t, wrist_rot, wrist_pos))
        np.testing.assert_array_equal(item["sphere"].numpy(), points_in_frame(
            pts, nrm, sphere_idx, obj_rot, obj_t, wrist_rot[:, None] @ sr,
            wrist_pos[:, None] + np.einsum("tij,tkj->tki", wrist_rot, sj)))
        np.testing.assert_array_equal(item["sphere_mask"].numpy(), sphere_idx >= 0)
        np.testing.assert_array_equal(item["init_joints"].numpy(), sj)
        np.testing.assert_array_equal(item["cube_valid"].numpy(), valid)


def test_sphere_cache_is_the_same_for_one_and_two_workers(trained, tmp_path, open_hand):
    template = template_joints(HandModel(open_hand)).numpy()
    args = (trained / "data/frames", trained / "data/cube", trained / "data/init_joints")
    build_sphere(*args, tmp_path / "one", SphereParams(radius=0.025, k=64, workers=1), template)
    build_sphere(*args, tmp_path / "two", SphereParams(radius=0.025, k=64, workers=2), template)
    assert _digest(tmp_path / "one") == _digest(tmp_path / "two")
    assert _digest(tmp_path / "one") == _digest(trained / "data/sphere")   # the stage's cache (k=64 default)
    build_sphere(*args, tmp_path / "none", SphereParams(radius=0.0, k=64, workers=1), template)
    empty = WindowDataset(trained / "data/frames", trained / "data/cube", ("train",), sphere_dir=tmp_path / "none",
                          with_cube=False)
    assert not empty[0]["sphere_mask"].any()


@pytest.mark.parametrize("mode", ["none", "kfold"])
def test_train_modes_none_and_kfold(mode, tmp_path, tiny_caches, open_hand_path, monkeypatch):
    _project(tmp_path, tiny_caches, open_hand_path, init_joints={"train_mode": mode, "folds": 2})
    monkeypatch.chdir(tmp_path)
    _run("train_init")
    _run("init_joints")
    stored = _stored_joints(tmp_path / "data/init_joints", tmp_path / "data/frames")
    ds, plain = _plain_predictions(tmp_path)
    train_rows = np.flatnonzero(ds.sequences["split"] == "train")
    if mode == "none":
        for name in plain:
            np.testing.assert_array_equal(stored[name], plain[name])
        return
    # kfold: each train segment is predicted by the model trained without its object
    params = dataclass_params(InitTrainParams, load_params(tmp_path / "params.yaml")["train_init"], "train_init")
    groups = kfold_groups(sorted(ds.sequences.loc[train_rows, "object"].unique()), 2, 0)
    objects = sorted(o for g in groups for o in g)
    for f, group in enumerate(groups):
        rest = tuple(o for o in objects if o not in group)
        model = train_init_net(tmp_path / "data/frames", tmp_path / "data/cube", params, tmp_path / f"again{f}",
                               objects=rest, progress=False, hand=_hand(tmp_path)).model
        for i in train_rows:
            name = ds.sequences["sequence"][i]
            if ds.sequences["object"][i] in group:
                np.testing.assert_allclose(stored[name], predict_segment(model, ds, int(i)), atol=1e-6)
                assert np.abs(stored[name] - plain[name]).max() > 1e-4
    val = ds.sequences["sequence"][np.flatnonzero(ds.sequences["split"] == "val")[0]]
    np.testing.assert_array_equal(stored[val], plain[val])


def test_error_scale_stores_the_truth_plus_that_fraction_of_every_split_s_error(tmp_path, tiny_caches,
                                                                                open_hand_path, monkeypatch):
    _project(tmp_path, tiny_caches, open_hand_path, init_joints={"train_mode": "none", "error_scale": 0.25})
    monkeypatch.chdir(tmp_path)
    _run("train_init")
    _run("init_joints")
    stored = _stored_joints(tmp_path / "data/init_joints", tmp_path / "data/frames")
    ds, plain = _plain_predictions(tmp_path)
    assert set(ds.sequences["split"]) >= {"train", "val"}
    for i, name in enumerate(ds.sequences["sequence"]):
        gt = ground_truth(ds, i)
        np.testing.assert_allclose(stored[name] - gt, 0.25 * (plain[name] - gt), atol=1e-6)
    summary = json.loads((tmp_path / "metrics/init_joints.json").read_text())
    assert summary["error_scale"] == 0.25


def test_scale_error_interpolates_between_the_truth_and_the_prediction():
    rng = np.random.default_rng(0)
    gt, pred = rng.normal(size=(2, 7, 21, 3)).astype(np.float32)
    np.testing.assert_allclose(scale_error(pred, gt, 0.0), gt, atol=1e-7)
    np.testing.assert_allclose(scale_error(pred, gt, 1.0), pred, atol=1e-6)
    half = scale_error(pred, gt, 0.5)
    np.testing.assert_allclose(np.linalg.norm(half - gt, axis=-1), 0.5 * np.linalg.norm(pred - gt, axis=-1), atol=1e-6)
    assert half.dtype == np.float32
    with pytest.raises(ValueError, match="init_joints.error_scale must be in"):
        dataclass_params(InitJointsParams, {"error_scale": 1.5}, "init_joints")


def test_init_joints_refuses_a_model_trained_on_other_cube_points(trained, tmp_path, monkeypatch, capsys):
    shutil.copytree(trained, tmp_path / "project")
    monkeypatch.chdir(tmp_path / "project")
    params = load_params("params.yaml")
    params["train_init"]["cube_points"] += 1
    Path("params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    before = _digest(Path("data/init_joints"))
    assert __import__("stages.init_joints", fromlist=["main"]).main() == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"stages.init_joints: error: params.yaml: train_init.cube_points is {TINY_TRAIN['cube_points'] + 1} "
                   f"but models/init.pt was trained with {TINY_TRAIN['cube_points']}"), err
    assert _digest(Path("data/init_joints")) == before


def test_residual_moments_exact():
    r = np.broadcast_to(np.array([1.0, 2.0, 3.0])[:, None, None], (3, 21, 3))
    q = np.broadcast_to(np.array([2.0, -2.0])[:, None, None], (2, 21, 3))
    ms, rho = residual_moments([r, q])
    np.testing.assert_allclose(ms, (1 + 4 + 9 + 4 + 4) / 5)
    np.testing.assert_allclose(rho, (1 * 2 + 2 * 3 - 4) / (1 + 4 + 4))   # lags never cross segments


def test_ar1_noise_has_the_requested_variance_and_autocorrelation():
    sigma = np.full((21, 3), 0.004)
    sigma[0] = 0
    rho = np.full((21, 3), 0.8)
    x = ar1_noise(NoiseModel(sigma, rho), 50_000, np.random.default_rng(0))
    ms, r = residual_moments([x])
    np.testing.assert_allclose(ms[1:], 0.004 ** 2, rtol=0.06)
    np.testing.assert_allclose(r[1:], 0.8, atol=0.02)
    assert (x[:, 0] == 0).all()


def test_calibrated_noise_brings_the_train_error_to_the_val_error():
    rng = np.random.default_rng(1)
    val_sigma = np.full((21, 3), 0.010)
    val_sigma[11:] = 0.002                  # joints where val is better than train: no noise there
    train = [ar1_noise(NoiseModel(np.full((21, 3), 0.004), np.full((21, 3), 0.5)), 4000, rng) for _ in range(5)]
    val = [ar1_noise(NoiseModel(val_sigma, np.full((21, 3), 0.9)), 4000, rng) for _ in range(5)]
    noise = calibrate_noise(train, val)
    assert (noise.sigma[0] == 0).all() and (noise.sigma[11:] == 0).all()
    np.testing.assert_allclose(noise.sigma[1:11], np.sqrt(0.010 ** 2 - 0.004 ** 2), rtol=0.1)
    np.testing.assert_allclose(noise.rho[1:], 0.9, atol=0.03)
    noisy = add_noise({f"s{i}": r.astype(np.float32) for i, r in enumerate(train)}, noise, seed=0)
    ms_noisy, _ = residual_moments(list(noisy.values()))
    ms_val, _ = residual_moments(val)
    np.testing.assert_allclose(ms_noisy[1:11], ms_val[1:11], rtol=0.15)
    again = add_noise({f"s{i}": r.astype(np.float32) for i, r in enumerate(train)}, noise, seed=0)
    for name in noisy:
        np.testing.assert_array_equal(noisy[name], again[name])


def test_kfold_groups_partition_the_objects():
    objects = [f"o{i}" for i in range(7)]
    groups = kfold_groups(objects, 3, seed=0)
    assert sorted(o for g in groups for o in g) == sorted(objects)
    assert sorted(len(g) for g in groups) == [2, 2, 3]
    assert groups == kfold_groups(list(reversed(objects)), 3, seed=0)
    with pytest.raises(ValueError, match="exceeds"):
        kfold_groups(objects[:2], 3, seed=0)


def test_a_shape_reading_initializer_trains_and_is_fed_each_segment_s_beta(tmp_path, tiny_caches, open_hand_path,
                                                                           monkeypatch):
    from model.fit_mano import template_betas
    from pipeline.hand.layer import load_hand_model

    _project(tmp_path, tiny_caches, open_hand_path, train_init={"shape_input": True},
             init_joints={"train_mode": "none"})
    monkeypatch.chdir(tmp_path)
    _run("train_init")
    _run("init_joints")
    model = load_model(tmp_path / "models/init.pt").net
    hand = load_hand_model(tmp_path / "data/hand/open_hand_right.pkl")
    assert model.shape_dim == hand.num_betas and model.config["shape_dropout"] == 0.5
    ds = WindowDataset(tmp_path / "data/frames", tmp_path / "data/cube", ("train", "val"),
                       cube_points=TINY_TRAIN["cube_points"], hand=hand)
    blind = WindowDataset(tmp_path / "data/frames", tmp_path / "data/cube", ("train", "val"),
                          cube_points=TINY_TRAIN["cube_points"])
    first = ds.sequences.iloc[0]
    np.testing.assert_allclose(ds.betas[0], template_betas(hand, first["hand_template"]), atol=1e-5)
    assert np.abs(ds.betas).max() > 0.1        # the tiny data's subjects have shapes of their own
    stored = _stored_joints(tmp_path / "data/init_joints", tmp_path / "data/frames")
    for i, name in enumerate(ds.sequences["sequence"]):
        np.testing.assert_array_equal(stored[name], predict_segment(model, ds, i))
    name = ds.sequences["sequence"][0]
    assert np.abs(stored[name] - predict_segment(model, blind, 0)).max() > 1e-7   # the beta reached the network
    params = dataclass_params(InitTrainParams, {**TINY_TRAIN, "shape_input": True}, "train_init")
    with pytest.raises(ValueError, match="needs the hand model"):
        train_init_net(tmp_path / "data/frames", tmp_path / "data/cube", params, tmp_path / "again", progress=False)
