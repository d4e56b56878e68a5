"""Reading one mesh file: the single loader behind every object mesh the project reads
(the objects library, the caches' ``objects/`` meshes, dataset meshes, ``gears predict`` and
``gears evaluate`` inputs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pipeline.data.records import DataFormatError

MESH_SUFFIXES = (".ply", ".obj", ".stl")


def read_mesh(path: str | Path, *, process: bool = False) -> trimesh.Trimesh:
    """The mesh of a ply, obj or stl file as one Trimesh (a scene's parts merged), in its own
    frame and units.

    process=False keeps the vertices and their order exactly as stored (contact maps, samples
    and caches index them); True lets trimesh merge duplicate vertices and drop unused ones
    (the objects stage, before its repairs). Raises DataFormatError naming the file for an
    unknown suffix, a missing or unreadable file, no triangles or non-finite vertices.
    """
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise DataFormatError(f"{path}: unknown mesh format '{path.suffix}' (expected "
                              f"{', '.join(s[1:] for s in MESH_SUFFIXES)})")
    if not path.is_file():
        raise DataFormatError(f"{path}: mesh file not found")
    try:
        mesh = trimesh.load(path, process=process, force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise DataFormatError(f"{path}: cannot read mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise DataFormatError(f"{path}: no triangles in mesh")
    if not np.isfinite(mesh.vertices).all():
        raise DataFormatError(f"{path}: mesh has NaN or infinite vertices")
    return mesh
