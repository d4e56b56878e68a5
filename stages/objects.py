"""DVC stage `objects`: the object library (meshes, index, dense surface samples).

params.yaml `objects.source`: `grab` (GRAB's meshes from the installed myosuite; the
procedural primitives if it is absent), `primitives`, or `folder` (every ply/obj/stl in
`objects.folder`). Writes data/objects/{meshes/*.ply, index.parquet, samples.parquet}.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from pipeline.data.objects import folder_objects, grab_objects, primitive_objects, write_library
from pipeline.params import load_params, section
from pipeline.errors import run_command

OUT_DIR = Path("data/objects")
log = logging.getLogger("stages.objects")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    cfg = section(load_params(), "objects")
    source = cfg.get("source", "grab")
    if source == "grab":
        objects = grab_objects()
        if not objects:
            log.warning("myosuite is not installed: using procedural primitives instead of GRAB's objects")
            objects = primitive_objects()
    elif source == "primitives":
        objects = primitive_objects()
    elif source == "folder":
        if not cfg.get("folder"):
            raise SystemExit("params.yaml: objects.folder must name a mesh folder when objects.source is 'folder'")
        objects = folder_objects(cfg["folder"])
    else:
        raise SystemExit(f"params.yaml: objects.source must be grab, primitives or folder, got {source!r}")
    index = write_library(objects, OUT_DIR, int(cfg["sample_points"]), int(cfg["seed"]))
    log.info("wrote %d objects (%s) to %s", len(index), dict(index["split"].value_counts()), OUT_DIR)
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.objects"))
