"""What a network was trained on, as its model file records it, and the checks that whatever
runs it feeds it the same.

A model file (:mod:`model.model_io`) holds a :class:`TrainedInputs`: the frame rate, the
object's dense sample, the cube sensor (initializer) or the sphere sensor (displacement
network), the network's length scale (metres per network unit: it divides every length fed
in), the trajectory-feature layout (initializer) and the sha256 of the hand model file. The
training code fills it from the caches' own metadata (:func:`init_inputs`,
:func:`disp_inputs`); inference takes its sensor settings from it (:class:`SensorSettings`)
and refuses a params file, flag or cache that disagrees (:func:`check_params`,
:func:`check_hand`, :func:`check_cube_cache`), naming both values.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping


from pipeline.data.feature_cache import check_schema, read_sequences
from pipeline.errors import UserError
from pipeline.geometry.trajectory_feature import TRAJ_DIM, TRAJ_OFFSETS

# the layout of pipeline.geometry.trajectory_feature.trajectory_features: per time offset (frames at the model
# rate), 12 channels in this order
TRAJECTORY_FEATURE = {"offsets": [int(o) for o in TRAJ_OFFSETS],
                      "channels": ["nearest_point_offset:3", "wrist_offset:3", "rotation_6d:6"],
                      "dim": int(TRAJ_DIM)}


class ModelSettingsError(UserError):
    """A params file, flag, cache or pair of model files that disagrees with what a model
    was trained on."""


@dataclass(frozen=True)
class CubeInputs:
    """The initializer's cube sensor: side (m), center (3,) m in the wrist frame (resolved:
    never None), points fed per frame, max_wrist_distance (m: a wrist farther from the
    object gives an empty crop)."""

    side: float
    center: tuple[float, float, float]
    points: int
    max_wrist_distance: float


@dataclass(frozen=True)
class TrainedInputs:
    """What one network was trained on.

    fps: frames.fps; hand_sha256: of the hand model file (hand.model_path); length_scale:
    the network's (m per unit); sample_points, sample_seed: the object's dense sample
    (sensor.cube.sample_points / seed) the sensors index; cube and trajectory_feature: the
    initializer's; sphere_radius (m) and sphere_k: the displacement network's."""

    fps: float
    hand_sha256: str
    length_scale: float
    sample_points: int
    sample_seed: int
    cube: CubeInputs | None = None
    trajectory_feature: dict | None = None
    sphere_radius: float | None = None
    sphere_k: int | None = None

    def to_dict(self) -> dict:
        """Plain containers only (what ``torch.load(weights_only=True)`` reads back)."""
        out: dict[str, Any] = {"fps": float(self.fps), "hand_sha256": self.hand_sha256,
                               "length_scale": float(self.length_scale), "sample_points": int(self.sample_points),
                               "sample_seed": int(self.sample_seed), "cube": None,
                               "trajectory_feature": self.trajectory_feature,
                               "sphere_radius": None if self.sphere_radius is None else float(self.sphere_radius),
                               "sphere_k": None if self.sphere_k is None else int(self.sphere_k)}
        if self.cube is not None:
            out["cube"] = {"side": float(self.cube.side), "center": [float(c) for c in self.cube.center],
                           "points": int(self.cube.points), "max_wrist_distance": float(self.cube.max_wrist_distance)}
        return out

    @classmethod
    def from_dict(cls, record: Mapping) -> "TrainedInputs":
        """The inverse of :meth:`to_dict`; KeyError / TypeError on a malformed record."""
        cube = record["cube"]
        if cube is not None:
            cube = CubeInputs(float(cube["side"]), tuple(float(c) for c in cube["center"]), int(cube["points"]),
                              float(cube["max_wrist_distance"]))
        return cls(float(record["fps"]), str(record["hand_sha256"]), float(record["length_scale"]),
                   int(record["sample_points"]), int(record["sample_seed"]), cube, record["trajectory_feature"],
                   record["sphere_radius"], record["sphere_k"])

    def param_values(self) -> dict[str, Any]:
        """The recorded settings by their params.yaml key."""
        out: dict[str, Any] = {"frames.fps": self.fps, "sensor.cube.sample_points": self.sample_points,
                               "sensor.cube.seed": self.sample_seed}
        if self.cube is not None:
            out.update({"sensor.cube.side": self.cube.side, "sensor.cube.center": list(self.cube.center),
                        "train_init.cube_points": self.cube.points,
                        "sensor.cube.max_wrist_distance": self.cube.max_wrist_distance})
        if self.sphere_radius is not None:
            out.update({"sensor.sphere.radius": self.sphere_radius, "sensor.sphere.k": self.sphere_k})
        return out


def file_sha256(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _cache_params(directory: Path, files, kind: str) -> dict:
    """The params metadata every ``kind`` file of a cache records (they must all agree)."""
    found = {}
    for f in sorted(set(files)):
        found[f] = check_schema(directory / f, kind)
    values = list(found.values())
    if not values:
        raise ModelSettingsError(f"{directory}: no {kind} files")
    for f, v in found.items():
        if v != values[0]:
            raise ModelSettingsError(f"{directory / f}: written with other settings than the rest of the "
                                     f"{kind} cache ({v} vs {values[0]}); rerun the stage that writes it")
    return values[0]


def frames_fps(frames_dir: str | Path) -> float:
    """The frame rate recorded in the frames cache."""
    frames_dir = Path(frames_dir)
    return float(_cache_params(frames_dir, read_sequences(frames_dir)["file"], "frames")["fps"])


def init_inputs(frames_dir: str | Path, cube_dir: str | Path, cube_points: int, hand_sha256: str,
                length_scale: float) -> TrainedInputs:
    """The initializer's record, from the frames and cube caches' metadata and the points
    fed per frame (train_init.cube_points, at most the cube cache's n_points)."""
    frames_dir, cube_dir = Path(frames_dir), Path(cube_dir)
    cube = _cache_params(cube_dir, read_sequences(frames_dir)["file"], "cube")
    if cube_points > cube["n_points"]:
        raise ModelSettingsError(f"params.yaml: train_init.cube_points is {cube_points} but {cube_dir} holds "
                                 f"{cube['n_points']} points per frame (sensor.cube.n_points)")
    return TrainedInputs(frames_fps(frames_dir), hand_sha256, length_scale, int(cube["sample_points"]),
                         int(cube["seed"]),
                         CubeInputs(float(cube["side"]), tuple(float(c) for c in cube["center"]), int(cube_points),
                                    float(cube["max_wrist_distance"])), dict(TRAJECTORY_FEATURE))


def disp_inputs(frames_dir: str | Path, cube_dir: str | Path, sphere_dir: str | Path, hand_sha256: str,
                length_scale: float) -> TrainedInputs:
    """The displacement network's record, from the frames and sphere caches' metadata and
    the object samples the sphere cache indexes (``cube_dir/objects.parquet``)."""
    frames_dir = Path(frames_dir)
    sphere = _cache_params(Path(sphere_dir), read_sequences(frames_dir)["file"], "sphere")
    samples = check_schema(Path(cube_dir) / "objects.parquet", "object_samples")
    return TrainedInputs(frames_fps(frames_dir), hand_sha256, length_scale, int(samples["sample_points"]),
                         int(samples["seed"]), sphere_radius=float(sphere["radius"]), sphere_k=int(sphere["k"]))


@dataclass(frozen=True)
class SensorSettings:
    """What a predictor feeds its networks (from their model files): fps (the model's
    rate), cube (the initializer's sensor), sample_points and sample_seed (the object's dense
    sample), sphere_radius (m) and sphere_k (None without a displacement network),
    hand_sha256 (the hand model both were trained with)."""

    fps: float
    cube: CubeInputs
    sample_points: int
    sample_seed: int
    sphere_radius: float | None
    sphere_k: int | None
    hand_sha256: str


def _same(a: Any, b: Any) -> bool:
    """Equal settings: numbers within 1e-9 (relative or absolute), lists item by item."""
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b)))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-9)
    return a == b


def _show(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def sensor_settings(init: tuple[str, TrainedInputs], disp: tuple[str, TrainedInputs] | None) -> SensorSettings:
    """The settings of a predictor from its (name, record) of the initializer and the
    displacement network (None: none); the two must share the frame rate, object sample and
    hand model."""
    name, rec = init
    if rec.cube is None:
        raise ModelSettingsError(f"{name}: records no cube sensor: not an initializer's model file")
    if disp is not None:
        dname, drec = disp
        if drec.sphere_radius is None:
            raise ModelSettingsError(f"{dname}: records no sphere sensor: not a displacement network's model file")
        for what, a, b in (("frames.fps", rec.fps, drec.fps), ("sensor.cube.sample_points", rec.sample_points,
                                                               drec.sample_points),
                           ("sensor.cube.seed", rec.sample_seed, drec.sample_seed),
                           ("the hand model's sha256", rec.hand_sha256, drec.hand_sha256)):
            if not _same(a, b):
                raise ModelSettingsError(f"{name} was trained with {what} {_show(a)} but {dname} with {_show(b)}; "
                                         f"retrain them on the same data")
    radius, k = (None, None) if disp is None else (disp[1].sphere_radius, disp[1].sphere_k)
    return SensorSettings(rec.fps, rec.cube, rec.sample_points, rec.sample_seed, radius, k, rec.hand_sha256)


def _lookup(params: Mapping, key: str) -> tuple[bool, Any]:
    node: Any = params
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def check_params(params: Mapping, source: str, models: Mapping[str, TrainedInputs],
                 rest_center: tuple[float, float, float] | None = None) -> None:
    """Refuse a params dict (read from ``source``) that sets a key a model recorded to
    another value: ``ModelSettingsError("params.yaml: sensor.sphere.k is 128 but
    models/disp.pt was trained with 64")``. Keys the params do not set are not checked (the
    model's value is used). ``sensor.cube.center: null`` means the rest hand's box centre,
    ``rest_center`` (checked when given)."""
    for name, rec in models.items():
        for key, value in rec.param_values().items():
            present, given = _lookup(params, key)
            if not present:
                continue
            if key == "sensor.cube.center" and given is None:
                if rest_center is None:
                    continue
                given = list(rest_center)
            if not _same(given, value):
                raise ModelSettingsError(f"{source}: {key} is {_show(given)} but {name} was trained with "
                                         f"{_show(value)}")


def check_hand(hand_path: str | Path, source: str, models: Mapping[str, TrainedInputs]) -> None:
    """Refuse a hand model file (given by ``source``, e.g. ``params.yaml: hand.model_path``
    or ``--hand``) other than the one the models were trained with."""
    digest = file_sha256(hand_path)
    for name, rec in models.items():
        if digest != rec.hand_sha256:
            raise ModelSettingsError(f"{source}: {hand_path} has sha256 {digest[:12]}... but {name} was trained "
                                     f"with a hand model of sha256 {rec.hand_sha256[:12]}...")


def check_cube_cache(frames_dir: str | Path, cube_dir: str | Path, settings: SensorSettings, name: str) -> None:
    """Refuse frames / cube caches written with other settings than the initializer
    ``name`` was trained on (the predict stage feeds their cube crops)."""
    frames_dir, cube_dir = Path(frames_dir), Path(cube_dir)
    fps = frames_fps(frames_dir)
    if not _same(fps, settings.fps):
        raise ModelSettingsError(f"{frames_dir}: frames at {_show(fps)} fps but {name} was trained at "
                                 f"{_show(settings.fps)}")
    cube = _cache_params(cube_dir, read_sequences(frames_dir)["file"], "cube")
    c = settings.cube
    expected = {"side": c.side, "center": list(c.center), "max_wrist_distance": c.max_wrist_distance,
                "sample_points": settings.sample_points, "seed": settings.sample_seed}
    for key, value in expected.items():
        if not _same(cube.get(key), value):
            raise ModelSettingsError(f"{cube_dir}: sensor.cube.{key} is {_show(cube.get(key))} but {name} was "
                                     f"trained with {_show(value)}")
    if cube["n_points"] < c.points:
        raise ModelSettingsError(f"{cube_dir}: {cube['n_points']} points per frame but {name} was trained on "
                                 f"{c.points}")
