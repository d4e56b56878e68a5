"""parallel.backend ray: the frames and cube stages' work on a local Ray instance writes the
bytes the process backend writes; ray asked for without ray installed is one clear line."""

from __future__ import annotations

import hashlib
import importlib.util

import pytest

from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.data.sensor_cache import CubeParams, build_cube
from pipeline.params import ParamsError
from pipeline.parallel import ParallelParams, parallel_params

ray = pytest.importorskip("ray")
CUBE = CubeParams(center=(-0.08, -0.01, 0.02), n_points=200, sample_points=2048, workers=2)


def _digests(folder) -> dict[str, str]:
    return {f.relative_to(folder).as_posix(): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(folder.rglob("*")) if f.is_file()}


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


def _stages(tiny_mocap, hand_path, out, parallel: ParallelParams) -> None:
    build_frames({str(tiny_mocap): "mocap"}, hand_path, out / "frames", FrameParams(), workers=2, parallel=parallel)
    build_cube(out / "frames", out / "cube", CUBE, parallel)


def test_ray_writes_the_bytes_of_the_process_backend(tmp_path, tiny_mocap, open_hand_path, local_ray):
    _stages(tiny_mocap, open_hand_path, tmp_path / "process", ParallelParams())
    _stages(tiny_mocap, open_hand_path, tmp_path / "ray", ParallelParams(backend="ray"))
    for name in ("frames", "cube"):
        process, on_ray = _digests(tmp_path / "process" / name), _digests(tmp_path / "ray" / name)
        assert any(k.endswith(".parquet") for k in process) and len(process) > 2
        assert on_ray == process, name
    assert ray.is_initialized()          # a running instance is used and left running


def test_ray_without_ray_installed_names_the_extra(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(ParamsError) as err:
        parallel_params({"parallel": {"backend": "ray"}})
    assert str(err.value) == "params.yaml: parallel.backend is ray but ray is not installed: pip install 'gears[ray]'"
    assert parallel_params({}) == ParallelParams("process", None)
    with pytest.raises(ParamsError, match="parallel.backend must be one of process, ray"):
        parallel_params({"parallel": {"backend": "dask"}})
