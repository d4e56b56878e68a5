"""DVC stage `objects`: the object library (meshes, index, dense surface samples).

params.yaml `objects.source`: `grab` (GRAB's meshes from the installed myosuite; the
procedural primitives if it is absent), `primitives`, or `folder` (every ply/obj/stl in
`objects.folder`); params.yaml `object_variants` adds seeded per-axis scaled copies of every
training object (pipeline/data/object_variants.py). Writes data/objects/{meshes/*.ply, index.parquet, samples.parquet}.
"""

from __future__ import annotations

import logging
from pathlib import Path

from pipeline.data.object_variants import ObjectVariantsParams, scaled_variants
from pipeline.data.objects import ObjectsParams, folder_objects, grab_objects, primitive_objects, write_library
from pipeline.errors import exit_process
from pipeline.params import ParamsError, dataclass_params, section
from stages.stage import run_stage

OUT_DIR = Path("data/objects")
log = logging.getLogger("stages.objects")


def run(params: dict, timings: dict) -> None:
    cfg = dataclass_params(ObjectsParams, section(params, "objects"), "objects")
    source = cfg.source
    if source == "grab":
        objects = grab_objects()
        if not objects:
            log.warning("myosuite is not installed: using procedural primitives instead of GRAB's objects")
            objects = primitive_objects()
    elif source == "primitives":
        objects = primitive_objects()
    elif source == "folder":
        if not cfg.folder:
            raise ParamsError("params.yaml: objects.folder must name a mesh folder when objects.source is 'folder'")
        objects = folder_objects(cfg.folder)
    else:
        raise ParamsError(f"params.yaml: objects.source must be grab, primitives or folder, got {source!r}")
    variants = dataclass_params(ObjectVariantsParams, section(params, "object_variants"), "object_variants")
    copies = scaled_variants(objects, variants)
    if copies:
        log.info("adding %d scaled copies of the training objects (factors per axis in %s)",
                 len(copies), list(variants.scale))
    objects = objects + copies
    index = write_library(objects, OUT_DIR, cfg.sample_points, cfg.seed)
    log.info("wrote %d objects (%s) to %s", len(index), dict(index["split"].value_counts()), OUT_DIR)


def main() -> int:
    return run_stage("objects", run)


if __name__ == "__main__":
    exit_process(main())
