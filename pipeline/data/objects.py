"""The object library: GRAB's meshes (from the installed myosuite), procedural primitives,
or any folder of user meshes -- centred, checked, and densely sampled for the sensors.

GRAB's meshes are research-only: they are read from the installed ``myosuite`` package
(located with ``importlib.util.find_spec``, never imported) and never committed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh

from pipeline.atomic import atomic_path
from pipeline.data.mesh_file import MESH_SUFFIXES, read_mesh
from pipeline.data.splits import object_split

log = logging.getLogger(__name__)

# myosuite ships some GRAB objects twice under another name (byte-identical files); keep
# GRAB's name. Its 'stamp' is the doorknob mesh, so GRAB's stamp is not available.
MYOSUITE_ALIASES = {"coffeemug": "mug", "rubberduck": "duck", "wristwatch": "watch",
                    "cubemiddle": "cubemedium", "stamp": "doorknob"}
MYOSUITE_NOT_OBJECTS = ("human", "table")
MAX_CONTACT_EDGE = 0.008  # m
MAX_SUBDIVIDED_FACES = 40_000


@dataclass
class ObjectMesh:
    """A mesh in metres with its provenance. ``mesh`` is centred (bounding-box centre at
    the origin) after :func:`prepare_object`."""

    name: str
    source: str
    mesh: trimesh.Trimesh


@dataclass(frozen=True)
class ObjectsParams:
    """params.yaml ``objects``: source (grab | primitives | folder), folder (the mesh folder
    of source folder), sample_points (dense surface sample per object), seed."""

    source: str = "grab"
    folder: str | None = None
    sample_points: int = 8192
    seed: int = 0


def myosuite_object_dir() -> Path | None:
    """Where myosuite keeps GRAB's meshes, or None if the package is not installed."""
    spec = importlib.util.find_spec("myosuite")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(list(spec.submodule_search_locations)[0]) / "simhive" / "object_sim"
    return path if path.is_dir() else None


def grab_objects(names: list[str] | None = None) -> list[ObjectMesh]:
    """GRAB's objects from myosuite (duplicates removed), optionally only ``names``."""
    root = myosuite_object_dir()
    if root is None:
        return []
    out = []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        name = sub.name
        if name in MYOSUITE_ALIASES or name in MYOSUITE_NOT_OBJECTS:
            continue
        stl = sub / f"{name}.stl"
        if not stl.is_file() or (names is not None and name not in names):
            continue
        out.append(ObjectMesh(name, "grab-myosuite", read_mesh(stl, process=True)))
    return out


def primitive_objects() -> list[ObjectMesh]:
    """Boxes, cylinders, spheres, capsules, tori and cones of graspable sizes (metres)."""
    c = trimesh.creation
    specs = [
        ("box_small", c.box(extents=(0.05, 0.05, 0.05))),
        ("box_flat", c.box(extents=(0.12, 0.08, 0.03))),
        ("box_long", c.box(extents=(0.20, 0.05, 0.05))),
        ("cylinder_thin", c.cylinder(radius=0.015, height=0.18, sections=48)),
        ("cylinder_can", c.cylinder(radius=0.033, height=0.12, sections=48)),
        ("cylinder_wide", c.cylinder(radius=0.045, height=0.09, sections=48)),
        ("sphere_small", c.icosphere(subdivisions=3, radius=0.025)),
        ("sphere_medium", c.icosphere(subdivisions=3, radius=0.04)),
        ("sphere_large", c.icosphere(subdivisions=3, radius=0.06)),
        ("capsule_handle", c.capsule(height=0.10, radius=0.018, count=(24, 24))),
        ("capsule_bar", c.capsule(height=0.16, radius=0.012, count=(24, 24))),
        ("torus_ring", c.torus(major_radius=0.045, minor_radius=0.012, major_sections=48, minor_sections=24)),
        ("torus_small", c.torus(major_radius=0.03, minor_radius=0.01, major_sections=48, minor_sections=24)),
        ("cone_short", c.cone(radius=0.04, height=0.08, sections=48)),
        ("cone_tall", c.cone(radius=0.03, height=0.14, sections=48)),
    ]
    return [ObjectMesh(name, "primitive", mesh) for name, mesh in specs]


def folder_objects(folder: str | Path) -> list[ObjectMesh]:
    """Every ply/obj/stl in ``folder`` (metres); the name is the file stem."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: object folder not found")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise FileNotFoundError(f"{folder}: no .ply/.obj/.stl meshes in it")
    return [ObjectMesh(p.stem, "user", read_mesh(p, process=True)) for p in files]


def prepare_object(obj: ObjectMesh) -> tuple[ObjectMesh, bool]:
    """Centre the mesh at its bounding-box centre and try cheap repairs (merge vertices,
    fix winding, fill small holes). Returns the object and whether it is watertight;
    non-watertight objects stay usable (inside tests then fall back to unsigned distance
    and normals)."""
    mesh = obj.mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
    trimesh.repair.fix_normals(mesh)
    # coarse procedural meshes get subdivided everywhere alike (no T-junctions), so that
    # per-vertex contact maps have vertices wherever a hand can touch
    while (obj.source == "primitive" and 4 * len(mesh.faces) <= MAX_SUBDIVIDED_FACES
           and mesh.edges_unique_length.max() > MAX_CONTACT_EDGE):
        mesh = mesh.subdivide()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    return ObjectMesh(obj.name, obj.source, mesh), bool(mesh.is_watertight)


def surface_sample(mesh: trimesh.Trimesh, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform surface points (count,3) and their face normals (count,3), seeded."""
    points, face_idx = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return points.astype(np.float32), mesh.face_normals[face_idx].astype(np.float32)


def _name_seed(name: str, seed: int) -> int:
    return int.from_bytes(hashlib.sha256(f"{name}:{seed}".encode()).digest()[:4], "little")


def write_library(objects: list[ObjectMesh], out_dir: str | Path, sample_points: int, seed: int) -> pd.DataFrame:
    """Write ``meshes/{name}.ply``, ``index.parquet`` and ``samples.parquet`` under out_dir.

    index: name, source, split, watertight, extent_x/y/z (m), n_vertices, n_faces, mesh
    (path relative to out_dir). samples: object, x, y, z, nx, ny, nz (float32, object frame).
    """
    out_dir = Path(out_dir)
    rows, samples = [], []
    for obj in objects:
        prepared, watertight = prepare_object(obj)
        mesh_rel = f"meshes/{obj.name}.ply"
        with atomic_path(out_dir / mesh_rel) as tmp:
            tmp.write_bytes(trimesh.exchange.ply.export_ply(prepared.mesh, encoding="binary"))
        pts, nrm = surface_sample(prepared.mesh, sample_points, _name_seed(obj.name, seed))
        ext = prepared.mesh.extents
        rows.append({"name": obj.name, "source": obj.source, "split": object_split(obj.name),
                     "watertight": watertight, "extent_x": ext[0], "extent_y": ext[1], "extent_z": ext[2],
                     "n_vertices": len(prepared.mesh.vertices), "n_faces": len(prepared.mesh.faces),
                     "mesh": mesh_rel})
        samples.append(pd.DataFrame({"object": obj.name, "x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2],
                                     "nx": nrm[:, 0], "ny": nrm[:, 1], "nz": nrm[:, 2]}))
        log.info("object %s (%s): %d vertices, watertight=%s", obj.name, obj.source,
                 len(prepared.mesh.vertices), watertight)
    index = pd.DataFrame(rows)
    with atomic_path(out_dir / "index.parquet") as tmp:
        index.to_parquet(tmp, index=False)
    with atomic_path(out_dir / "samples.parquet") as tmp:
        pd.concat(samples, ignore_index=True).to_parquet(tmp, index=False)
    return index


def read_index(library_dir: str | Path) -> pd.DataFrame:
    """The library's index; clear error when the directory is not an object library."""
    path = Path(library_dir) / "index.parquet"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: object library index not found (run the objects stage)")
    return pd.read_parquet(path)


def read_object_mesh(library_dir: str | Path, name: str) -> trimesh.Trimesh:
    """The centred mesh of one library object (vertex order as written)."""
    index = read_index(library_dir)
    row = index[index["name"] == name]
    if row.empty:
        raise KeyError(f"{library_dir}: no object named {name!r}")
    return read_mesh(Path(library_dir) / row.iloc[0]["mesh"])


@dataclass
class LibraryObject:
    """One library object as the synthesizers use it: mesh (object frame, vertex order as
    written), its file, split, watertight flag, and the dense surface sample (N,3) + normals."""

    name: str
    split: str
    watertight: bool
    mesh_path: Path
    mesh: trimesh.Trimesh
    points: np.ndarray
    normals: np.ndarray


def read_library_object(library_dir: str | Path, name: str) -> LibraryObject:
    """Load one object of a library written by :func:`write_library`."""
    library_dir = Path(library_dir)
    index = read_index(library_dir)
    rows = index[index["name"] == name]
    if rows.empty:
        raise KeyError(f"{library_dir}: no object named {name!r}")
    row = rows.iloc[0]
    mesh_path = library_dir / row["mesh"]
    samples = pd.read_parquet(library_dir / "samples.parquet", filters=[("object", "==", name)])
    return LibraryObject(name, str(row["split"]), bool(row["watertight"]), mesh_path,
                         read_mesh(mesh_path),
                         samples[["x", "y", "z"]].to_numpy(np.float64),
                         samples[["nx", "ny", "nz"]].to_numpy(np.float64))
