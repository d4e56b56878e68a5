"""The frames and cube caches: exact round trips, worker-count invariance, schema checks,
compactness, and the windowed torch Dataset (coordinates rebuilt exactly, bounded memory)."""

from __future__ import annotations

import hashlib
import shutil
import tracemalloc

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from model.dataset import WindowDataset, window_starts
from pipeline.data.feature_cache import CacheError, check_schema, read_object_samples, write_row_groups
from pipeline.data.frames import FrameParams, sequence_seed
from pipeline.data.frames_build import build_frames
from pipeline.data.sensor_cache import (CubeParams, build_cube, joint_frames, sphere_indices, sphere_table,
                                        unpack_sphere)
from pipeline.geometry.sensors import CubeSpec, ObjectPoints, cube_sensor

CENTER = (-0.08, -0.01, 0.02)


@pytest.fixture(scope="module")
def caches(tmp_path_factory, tiny_mocap, open_hand_path):
    out = tmp_path_factory.mktemp("caches")
    table = build_frames({str(tiny_mocap): "mocap"}, open_hand_path, out / "frames", FrameParams(), workers=1)
    params = CubeParams(side=0.18, center=CENTER, n_points=500, sample_points=2048, workers=1)
    build_cube(out / "frames", out / "cube", params)
    return out, table, params


def _digest(folder):
    h = hashlib.sha256()
    for f in sorted(folder.rglob("*.parquet")):
        h.update(f.relative_to(folder).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def test_frames_cover_both_hands_and_are_partitioned(caches):
    out, table, _ = caches
    assert len(table) >= 3 and table["mirrored"].any() and (~table["mirrored"]).any()
    assert set(table["side"]) == {"right", "left"}
    for f in table["file"].unique():
        assert f.startswith("split=train/object=")
        check_schema(out / "frames" / f, "frames")
        assert pq.ParquetFile(out / "frames" / f).metadata.num_row_groups == (table["file"] == f).sum()
    assert (table["frames"] >= 30).all()
    assert sorted(p.name for p in (out / "frames" / "objects").iterdir()) == ["box_flat.ply", "cylinder_can.ply"]


def test_cube_cache_equals_the_sensor_and_is_the_same_for_any_worker_count(caches, tmp_path):
    out, table, params = caches
    samples = read_object_samples(out / "cube" / "objects.parquet")
    seq = table.iloc[0]
    frames = pq.ParquetFile(out / "frames" / seq["file"]).read_row_group(int(seq["row_group"])).to_pandas()
    cube = pq.ParquetFile(out / "cube" / seq["file"]).read_row_group(int(seq["row_group"])).to_pandas()
    obj = ObjectPoints(*samples[seq["object"]])
    obj = obj.mirrored() if seq["mirrored"] else obj
    n = len(frames)
    stack = lambda col, shape: np.stack(frames[col].to_numpy()).astype(np.float64).reshape((n,) + shape)
    idx, valid, _ = cube_sensor(obj, stack("wrist_pos", (3,)), stack("wrist_rot", (3, 3)), stack("object_rot", (3, 3)),
                                stack("object_transl", (3,)), CubeSpec(0.18, CENTER, 500, 0.2),
                                sequence_seed(params.seed, seq["sequence"]))
    np.testing.assert_array_equal(np.stack(cube["cube_idx"].to_numpy()), idx)
    np.testing.assert_array_equal(cube["cube_valid"].to_numpy(), valid)
    assert valid.any()
    # two workers write the same bytes
    build_cube(out / "frames", tmp_path / "cube2", CubeParams(**{**params.__dict__, "workers": 2}))
    assert _digest(tmp_path / "cube2") == _digest(out / "cube")


def test_sphere_rows_round_trip_and_the_cache_is_compact(caches):
    out, table, _ = caches
    samples = read_object_samples(out / "cube" / "objects.parquet")
    seq = table.iloc[0]
    frames = pq.ParquetFile(out / "frames" / seq["file"]).read_row_group(int(seq["row_group"]))
    df = frames.to_pandas()
    n = len(df)
    get = lambda col, shape: np.stack(df[col].to_numpy()).astype(np.float64).reshape((n,) + shape)
    joints = get("joints_local", (21, 3))
    obj = ObjectPoints(*samples[seq["object"]])
    obj = obj.mirrored() if seq["mirrored"] else obj
    k = 300
    idx, counts = sphere_indices(obj, joints, get("wrist_pos", (3,)), get("wrist_rot", (3, 3)), get("object_rot", (3, 3)),
                                 get("object_transl", (3,)), 0.025, k, np.random.default_rng(0))
    assert counts.sum() > 0
    template = np.linspace(0, 0.1, 63).reshape(21, 3)      # any rest joints: the IK frames only travel
    rot = joint_frames(joints, template)
    t = sphere_table(frames.column("sequence"), frames.column("frame"), idx, counts, joints, rot, len(obj))
    back, back_counts = unpack_sphere(t, k)
    np.testing.assert_array_equal(back, idx)
    np.testing.assert_array_equal(back_counts, counts)
    # bytes per frame of cube + sphere (the published code: about 200 KB)
    path = out / "sphere_test.parquet"
    write_row_groups(path, [t], "sphere", {"k": k})
    sphere_bytes = path.stat().st_size / n
    cube_files = list((out / "cube").rglob("part-0.parquet"))
    cube_bytes = sum(f.stat().st_size for f in cube_files) / table["frames"].sum() * 2000 / 500
    assert sphere_bytes + cube_bytes < 20_000


def test_a_reader_refuses_another_schema_version(caches, tmp_path):
    path = tmp_path / "old.parquet"
    pq.write_table(pa.table({"x": [1]}).replace_schema_metadata({"gears.schema": "cube/0"}), path)
    with pytest.raises(CacheError, match="cube/0"):
        check_schema(path, "cube")
    with pytest.raises(CacheError, match="not found"):
        check_schema(tmp_path / "missing.parquet", "cube")


def test_window_starts():
    assert window_starts(29, 30, 15) == []
    assert window_starts(30, 30, 15) == [0]
    assert window_starts(61, 30, 15) == [0, 15, 30, 31]


def test_dataset_windows_rebuild_the_sensor_points(caches):
    out, table, _ = caches
    ds = WindowDataset(out / "frames", out / "cube", ("train",), cube_points=200)
    assert len(ds) == sum(len(window_starts(int(n), 30, 15)) for n in table["frames"])
    item = ds[0]
    assert item["traj"].shape == (30, 252) and item["joints"].shape == (30, 21, 3)
    assert item["cube"].shape == (30, 200, 6) and item["cube_valid"].dtype == torch.bool
    v = item["cube_valid"]
    pts = item["cube"][v][..., :3]
    assert (pts - torch.tensor(CENTER)).abs().max() <= 0.09 + 1e-5        # inside the 18 cm cube
    assert torch.allclose(item["cube"][v][..., 3:].norm(dim=-1), torch.ones(1), atol=1e-5)
    assert (item["cube"][~v] == 0).all()
    torch.testing.assert_close(item["joints"][:, 0], torch.zeros(30, 3))
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=True, generator=torch.Generator().manual_seed(0))
    batch = next(iter(loader))
    assert batch["cube"].shape == (4, 30, 200, 6)


def test_dataset_memory_does_not_grow_with_the_dataset(caches):
    out, table, _ = caches
    assert len(table) >= 3

    def peak_reading(windows):
        ds = WindowDataset(out / "frames", out / "cube", ("train",), cache_size=1)
        keep = np.isin(ds.windows[:, 0], windows)
        ds.windows = ds.windows[keep]
        tracemalloc.start()
        for i in range(len(ds)):
            ds[i]
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak, len(ds)

    one, n_one = peak_reading([0])
    every, n_all = peak_reading(list(range(len(table))))
    assert n_all > 2 * n_one
    # a reader that kept what it read would hold every segment: here the peak is one segment's
    assert every < 1.5 * one


def test_real_windows_are_listed_real_repeat_times_and_the_rest_once(caches, tmp_path):
    out, table, _ = caches
    frames = tmp_path / "frames"
    shutil.copytree(out / "frames", frames)
    seqs = pd.read_parquet(frames / "sequences.parquet")
    train = seqs.index[seqs["split"] == "train"]
    seqs.loc[train[1], "origin"] = "real"              # one train segment marked as a real capture
    seqs.to_parquet(frames / "sequences.parquet", index=False)
    once = WindowDataset(frames, out / "cube", ("train",), cache_size=1)
    thrice = WindowDataset(frames, out / "cube", ("train",), cache_size=1, real_repeat=3)
    plain = WindowDataset(out / "frames", out / "cube", ("train",), cache_size=1)
    np.testing.assert_array_equal(once.windows, plain.windows)   # 1: the windows as before, in their order
    real = int(np.flatnonzero(once.sequences["origin"] == "real")[0])
    n_real = int((once.windows[:, 0] == real).sum())
    assert n_real > 0
    assert (thrice.windows[:, 0] == real).sum() == 3 * n_real
    assert len(thrice) == len(once) + 2 * n_real
    np.testing.assert_array_equal(thrice.windows[thrice.windows[:, 0] != real], once.windows[once.windows[:, 0] != real])
    with pytest.raises(ValueError, match="real_repeat"):
        WindowDataset(frames, out / "cube", ("train",), real_repeat=0)
