"""The size-generalization benchmark (a stand-in for the paper's Table 2, InterCap's larger
objects, that needs no licensed data): the held-out test objects scaled up, and a few large
objects, with synthetic takes made by the embedded dataset's own generator, run through the
same canonicalization, methods, MANO fit and scoring as the evaluate stage.

The steps, each a function here that calls the library's own:

1. :func:`plan_objects` / :func:`write_benchmark_library`: the objects, an object library in
   the layout of ``data/objects`` (:func:`pipeline.data.objects.write_library`: meshes in
   metres, ``index.parquet``, ``samples.parquet``) plus ``benchmark.parquet`` (name, group,
   base, scale). Groups: ``x{s}`` (every base object scaled by s about its centre) and
   ``large`` (a base scaled so that its largest extent is a given length, 30-60 cm).
2. :func:`benchmark_mocap_params` + :func:`pipeline.data.synth.mocap.synthesize_mocap`: N
   takes per object (GRAB layout), seeded per (object name, take).
3. :func:`pipeline.data.frames_build.build_frames` and
   :func:`pipeline.data.sensor_cache.build_cube`: the frames and cube caches, with the
   dataset's frames and cube params.
4. :func:`predict_methods`: GEARS (:func:`model.predictions.predict_split`) and each Table 1
   baseline (:func:`model.baselines.runs.extract_split` + ``predict_split``).
5. :func:`fit_methods`: the same MANO fit for every method (:func:`model.predictions.fit_split`).
6. :func:`model.scoring.score_split` and :func:`group_summaries`: per group, the layout of
   :func:`model.scoring.summary` (``full`` is GEARS; ``minus_full`` each baseline minus GEARS
   with a paired bootstrap interval).

Names: a benchmark object's name has no ``_`` (GRAB file stems are ``{object}_{intent}_{take}``
and the object is the part before the first ``_``) and is none of GRAB's held-out names, so
:func:`pipeline.data.splits.object_split` labels every benchmark segment ``train``: the
benchmark's caches hold that one split (:func:`benchmark_split`), which says nothing about
how the objects were used (they are derived from test objects and never trained on).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import trimesh

from model.baselines.runs import extract_split, predict_split as predict_baseline
from model.inference_params import FitParams
from model.predictions import fit_split, predict_split
from model.predictor import GearsPredictor
from model.scoring import summary
from pipeline.atomic import atomic_path
from pipeline.data.frames import FrameParams
from pipeline.data.frames_build import build_frames
from pipeline.data.objects import ObjectMesh, primitive_objects, read_index, read_object_mesh, write_library
from pipeline.data.sensor_cache import CubeParams, build_cube
from pipeline.data.splits import TEST_OBJECTS, VAL_OBJECTS, object_split
from pipeline.data.synth.mocap import MocapParams
from pipeline.errors import UserError
from pipeline.hand.layer import HandModel
from pipeline.parallel import ParallelParams

PRIMITIVE = "primitive:"          # a base named "primitive:<name>" is one of pipeline.data.objects.primitive_objects
LARGE = "large"
GEARS = "full"                    # GEARS's variant name in predictions, fits and scores
BASELINES = ("grip", "manipnet")  # the Table 1 methods the paper's Table 2 compares with
BENCHMARK_FILE = "benchmark.parquet"


class SizeBenchmarkError(UserError, ValueError):
    """A benchmark object that cannot be made: an unknown base object, a bad scale or extent,
    a name clash, or no segments to score."""


@dataclass(frozen=True)
class SizeBenchmarkParams:
    """params.yaml ``size_benchmark``.

    objects: library objects (of ``data/objects``) scaled by each of ``scales`` (factors > 1;
    None: the library's test-split objects);
    large: (base, extent) pairs, a base (a library object, or ``primitive:<name>`` of
    :func:`pipeline.data.objects.primitive_objects`) scaled uniformly so that its largest
    extent is ``extent`` metres; takes: synthesized sequences per object; seed: the
    synthesizer's (subjects and takes); iv_pitch: IV voxel pitch (m); methods: the Table 1
    baselines scored beside GEARS (each needs models/baselines/<method>.pt); workers: processes (synthesis, frames, cube, features, fit, scoring);
    threads: torch threads per process."""

    objects: tuple[str, ...] | None = None
    scales: tuple[float, ...] = (1.5, 2.0)
    large: tuple[tuple[str, float], ...] = (("primitive:torus_ring", 0.40), ("primitive:cylinder_thin", 0.45),
                                            ("primitive:capsule_bar", 0.55), ("primitive:box_long", 0.35))
    takes: int = 1
    seed: int = 0
    iv_pitch: float = 0.005
    methods: tuple[str, ...] = ("grip", "manipnet")
    workers: int = 2
    threads: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "large", tuple((str(b), float(e)) for b, e in self.large))  # YAML gives lists
        if self.takes < 1:
            raise ValueError(f"size_benchmark.takes must be at least 1, got {self.takes}")
        bad = [s for s in self.scales if not s > 1.0]
        if bad:
            raise ValueError(f"size_benchmark.scales must be factors above 1, got {bad}")
        bad = sorted(set(self.methods) - set(BASELINES))
        if bad:
            raise ValueError(f"size_benchmark.methods must be among {', '.join(BASELINES)}, got {bad}")
        bad = [e for _, e in self.large if not 0.3 <= e <= 0.6]
        if bad:
            raise ValueError(f"size_benchmark.large extents must be 0.3-0.6 m, got {bad}")


@dataclass(frozen=True)
class BenchmarkObject:
    """One benchmark object: its library ``name``, ``group`` (``x1p5``, ``x2``, ``large``),
    ``base`` (the object it is made from) and ``scale`` (the uniform factor applied to the
    base's centred mesh, unitless)."""

    name: str
    group: str
    base: str
    scale: float


def scale_group(scale: float) -> str:
    """The group of a scale factor: 1.5 -> ``x1p5``, 2.0 -> ``x2`` (no dot: DVC reads dotted
    metric names as paths)."""
    return f"x{scale:g}".replace(".", "p")


def scaled_name(base: str, scale: float) -> str:
    """A scaled object's name: the base without ``_`` then ``x`` and the factor with ``p`` for
    the point (``mug``, 1.5 -> ``mugx1p5``; ``mug``, 2 -> ``mugx2``)."""
    return f"{_stem(base)}x{f'{scale:g}'.replace('.', 'p')}"


def large_name(base: str, extent: float) -> str:
    """A large object's name: the base without ``_`` and its largest extent in cm
    (``primitive:torus_ring``, 0.40 m -> ``torusring40cm``)."""
    return f"{_stem(base)}{round(extent * 100):d}cm"


def _stem(base: str) -> str:
    return base.removeprefix(PRIMITIVE).replace("_", "")


def base_mesh(library_dir: str | Path, base: str) -> tuple[trimesh.Trimesh, str]:
    """The mesh of ``base`` (metres; a library object's as written, centred, or a primitive's
    as made) and its source (the library index's, or ``primitive``)."""
    if base.startswith(PRIMITIVE):
        found = {o.name: o for o in primitive_objects()}
        name = base.removeprefix(PRIMITIVE)
        if name not in found:
            raise SizeBenchmarkError(f"params.yaml: size_benchmark: no primitive {name!r}; there are "
                                     f"{', '.join(sorted(found))}")
        return found[name].mesh.copy(), found[name].source
    index = read_index(library_dir)
    rows = index[index["name"] == base]
    if rows.empty:
        raise SizeBenchmarkError(f"{Path(library_dir) / 'index.parquet'}: no object {base!r} to scale "
                                 f"(params.yaml: size_benchmark)")
    return read_object_mesh(library_dir, base), str(rows.iloc[0]["source"])


def plan_objects(library_dir: str | Path, p: SizeBenchmarkParams) -> list[BenchmarkObject]:
    """The benchmark's objects: every ``p.objects`` base (None: the library's test objects, in
    its index order) at each of ``p.scales``, then each ``p.large`` (base, extent) at the factor
    extent / (the base's largest extent)."""
    index = read_index(library_dir)
    bases = tuple(index.loc[index["split"] == "test", "name"]) if p.objects is None else p.objects
    missing = [b for b in bases if b not in set(index["name"])]
    if missing:
        raise SizeBenchmarkError(f"{Path(library_dir) / 'index.parquet'}: no object {missing[0]!r} to scale "
                                 f"(params.yaml: size_benchmark.objects)")
    plan = [BenchmarkObject(scaled_name(b, s), scale_group(s), b, float(s)) for s in p.scales for b in bases]
    for b, extent in p.large:
        mesh, _ = base_mesh(library_dir, b)
        plan.append(BenchmarkObject(large_name(b, extent), LARGE, b, float(extent / mesh.extents.max())))
    if not plan:
        raise SizeBenchmarkError(f"{Path(library_dir) / 'index.parquet'}: no test objects to scale and no large "
                                 f"objects (params.yaml: size_benchmark.objects / large)")
    names = [o.name for o in plan]
    clash = sorted({n for n in names if names.count(n) > 1} | {n for n in names if n in TEST_OBJECTS + VAL_OBJECTS})
    if clash:
        raise SizeBenchmarkError(f"params.yaml: size_benchmark: object names made twice or held-out names: "
                                 f"{', '.join(clash)}")
    return plan


def scaled_mesh(mesh: trimesh.Trimesh, scale: float) -> trimesh.Trimesh:
    """A copy of ``mesh`` scaled by ``scale`` about the origin (its centre, for a library mesh)."""
    out = mesh.copy()
    out.apply_scale(scale)
    return out


def write_benchmark_library(library_dir: str | Path, plan: list[BenchmarkObject], out_dir: str | Path,
                            sample_points: int, seed: int) -> pd.DataFrame:
    """The planned objects as an object library in ``out_dir`` (that of
    :func:`pipeline.data.objects.write_library`, which centres and repairs each mesh and draws
    ``sample_points`` surface points, seeded by name and ``seed``) plus ``benchmark.parquet``
    (name, group, base, scale); returns the library's index joined with the plan."""
    objects = []
    for o in plan:
        mesh, source = base_mesh(library_dir, o.base)
        objects.append(ObjectMesh(o.name, source, scaled_mesh(mesh, o.scale)))
    index = write_library(objects, out_dir, sample_points, seed)
    table = pd.DataFrame([dataclasses.asdict(o) for o in plan])
    with atomic_path(Path(out_dir) / BENCHMARK_FILE) as tmp:
        table.to_parquet(tmp, index=False)
    return index.merge(table, on="name")


def read_benchmark_objects(out_dir: str | Path) -> pd.DataFrame:
    """``benchmark.parquet`` of a library written by :func:`write_benchmark_library`."""
    path = Path(out_dir) / BENCHMARK_FILE
    if not path.is_file():
        raise SizeBenchmarkError(f"{path}: not a size-benchmark object library (no {BENCHMARK_FILE})")
    return pd.read_parquet(path)


def benchmark_mocap_params(mocap: MocapParams, names: list[str], takes: int, seed: int, workers: int) -> MocapParams:
    """The dataset's synthesizer settings (``raw_mocap``: subjects, left and release fractions,
    grid pitch, retries) for ``takes`` sequences of each of ``names``, seeded by ``seed``."""
    return dataclasses.replace(mocap, seed=seed, sequences_per_train_object=takes, sequences_per_heldout_object=takes,
                               objects=tuple(names), workers=workers)


def benchmark_split(names: list[str]) -> str:
    """The one split label the frames cache gives every segment of these objects (module
    docstring)."""
    splits = {object_split(n) for n in names}
    if len(splits) != 1:
        raise SizeBenchmarkError(f"size benchmark objects fall in several splits {sorted(splits)}")
    return splits.pop()


def build_caches(mocap_root: str | Path, hand_path: str | Path, out_dir: str | Path, frame_params: FrameParams,
                 cube_params: CubeParams, workers: int = 1, parallel: ParallelParams = ParallelParams()
                 ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The frames cache (``out_dir/frames``, :func:`pipeline.data.frames_build.build_frames`
    with the dataset's ``frame_params``) and cube cache (``out_dir/cube``,
    :func:`pipeline.data.sensor_cache.build_cube` with its ``cube_params``) of the takes under
    the GRAB-layout ``mocap_root``; returns the sequences table and the cube's per-segment stats."""
    out_dir = Path(out_dir)
    table = build_frames({str(mocap_root): "mocap"}, hand_path, out_dir / "frames", frame_params, workers,
                         parallel=parallel)
    stats = build_cube(out_dir / "frames", out_dir / "cube", dataclasses.replace(cube_params, workers=workers), parallel)
    return table, stats


def predict_methods(predictor: GearsPredictor, baselines: dict[str, tuple[object, object]], hand_path: str | Path,
                    frames_dir: str | Path, cube_dir: str | Path, split: str, out_dir: str | Path,
                    init_name: str = "the initializer", workers: int = 1,
                    parallel: ParallelParams = ParallelParams()) -> dict[str, Path]:
    """Every method's world joints (T,21,3, metres) of each segment of ``split``:
    ``out_dir/predictions/gears.parquet`` (variants ``full`` and ``init_only``) and, for each
    ``baselines`` method -> (its trained network, its ``Params``), its features
    (``out_dir/features/<method>/<split>.parquet``) and ``out_dir/predictions/<method>.parquet``.
    Returns {variant to fit: predictions file} (``full`` for GEARS, the method's name for a
    baseline)."""
    out_dir = Path(out_dir)
    (out_dir / "predictions").mkdir(parents=True, exist_ok=True)
    files = {GEARS: out_dir / "predictions" / "gears.parquet"}
    predict_split(predictor, frames_dir, cube_dir, split, files[GEARS], init_name)
    for method, (net, p) in baselines.items():
        features = out_dir / "features" / method
        extract_split(method, p, hand_path, frames_dir, cube_dir, split, features / f"{split}.parquet", workers, parallel)
        files[method] = out_dir / "predictions" / f"{method}.parquet"
        predict_baseline(method, net, p, hand_path, frames_dir, cube_dir, features, split, files[method])
    return files


def fit_methods(hand: HandModel, frames_dir: str | Path, predictions: dict[str, Path], split: str, out_dir: str | Path,
                fit: FitParams = FitParams(), parallel: ParallelParams = ParallelParams()) -> tuple[list[Path], pd.DataFrame]:
    """The MANO fit (the ``fit_mano`` stage's, ``fit``) of each variant's joints
    (``predictions``: variant -> file) -> ``out_dir/<variant>.parquet``; returns the fits files
    and the per-segment fit rows (variant, sequence, frames, fit_error_mm)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths, stats = [], []
    for variant, path in predictions.items():
        paths.append(out_dir / f"{variant}.parquet")
        stats.append(fit_split(hand, frames_dir, path, split, None, paths[-1], fit, workers=fit.workers,
                               parallel=parallel, variants=(variant,)))
    return paths, pd.concat(stats, ignore_index=True)


def group_summaries(scores: pd.DataFrame, objects: pd.DataFrame) -> dict:
    """Per group (in ``objects``' first-seen order; ``objects``: name, group, ...), the
    :func:`model.scoring.summary` of its objects' score rows (``scores``: rows of
    :func:`model.scoring.score_split`), with ``objects`` {name: base} added; a group without
    segments is left out."""
    out = {}
    for group, rows in objects.groupby("group", sort=False):
        part = scores[scores["object"].isin(rows["name"])]
        if part.empty:
            continue
        out[group] = {**summary(part), "objects": dict(zip(rows["name"], rows["base"]))}
    if not out:
        raise SizeBenchmarkError("size benchmark: no scored segments in any group")
    return out
