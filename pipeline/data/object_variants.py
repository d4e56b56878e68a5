"""More training objects from the ones there are: seeded, per-axis scaled copies of every
training object (params.yaml ``object_variants``; issue 16's object-variety lever).

A copy is the object's mesh stretched by its own factor along each of its axes, so its
curvatures, thicknesses and proportions differ from the original's, and the synthesizers
make new grasps on it. Held-out (val / test) objects are never copied, and a copy's name
(``{name}-v{k}``) is in no held-out list, so it is a training object too.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from pipeline.data.objects import ObjectMesh
from pipeline.data.splits import object_split

VARIANT_SEPARATOR = "-v"


@dataclass(frozen=True)
class ObjectVariantsParams:
    """params.yaml ``object_variants``: per_train_object (copies of each training object; 0:
    none), scale (low, high: the range each axis's factor is drawn from, uniformly), seed."""

    per_train_object: int = 0
    scale: tuple[float, float] = (0.75, 1.3)
    seed: int = 0

    def __post_init__(self):
        if self.per_train_object < 0:
            raise ValueError(f"object_variants.per_train_object must be >= 0, got {self.per_train_object}")
        if len(self.scale) != 2 or not 0 < self.scale[0] <= self.scale[1]:
            raise ValueError(f"object_variants.scale must be [low, high] with 0 < low <= high, got {list(self.scale)}")


def variant_name(name: str, k: int) -> str:
    """The name of the ``k``-th copy (k >= 1) of object ``name``."""
    return f"{name}{VARIANT_SEPARATOR}{k}"


def axis_factors(name: str, k: int, scale: tuple[float, float], seed: int) -> np.ndarray:
    """(3,) per-axis scale factors of copy ``k`` of ``name``: uniform in [low, high], seeded by
    the name, k and seed (so adding objects never changes another object's copies)."""
    digest = hashlib.sha256(f"{name}:{k}:{seed}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    return rng.uniform(scale[0], scale[1], size=3)


def scaled_variants(objects: list[ObjectMesh], params: ObjectVariantsParams) -> list[ObjectMesh]:
    """``params.per_train_object`` scaled copies of every training object in ``objects`` (in
    their order, copies 1..n of each). Vertex positions are in metres, scaled about the
    mesh's bounding-box centre; faces are shared with the original."""
    out = []
    for obj in objects:
        if object_split(obj.name) != "train":
            continue
        centre = obj.mesh.bounds.mean(axis=0)
        for k in range(1, params.per_train_object + 1):
            factors = axis_factors(obj.name, k, params.scale, params.seed)
            mesh = obj.mesh.copy()
            mesh.vertices = (mesh.vertices - centre) * factors + centre
            out.append(ObjectMesh(variant_name(obj.name, k), f"{obj.source}-scaled", mesh))
    return out
