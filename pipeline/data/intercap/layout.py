"""InterCap's folder layout (``<root>/Res/{sub:02d}/{obj:02d}/Seg_k/res.pkl``), its objects
(``<root>/objs/{obj:02d}.ply``, ids 1..10 = :data:`INTERCAP_OBJECTS`) and subjects."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.data.records import DataFormatError

INTERCAP_OBJECTS = ("suitcase", "skateboard", "soccerball", "umbrella", "racket", "toolbox",
                    "chair", "bottle", "cup", "stool")
# Subject genders as used by a third-party InterCap loader; pass ``gender=`` to override.
SUBJECT_GENDERS = {"01": "male", "02": "male", "03": "female", "04": "male", "05": "male",
                   "06": "female", "07": "female", "08": "female", "09": "female", "10": "male"}


def intercap_path_ids(path: str | Path) -> tuple[str, str, str]:
    """``.../Res/{sub}/{obj}/{seg}/res.pkl`` -> (subject '01', object id '05', segment 'Seg_0').

    Raises DataFormatError when the folders do not follow that layout."""
    path = Path(path)
    seg, obj, sub = path.parent.name, path.parent.parent.name, path.parent.parent.parent.name
    if not (sub.isdigit() and obj.isdigit()):
        raise DataFormatError(f"{path}: expected <root>/Res/<subject>/<object>/<segment>/res.pkl")
    return f"{int(sub):02d}", f"{int(obj):02d}", seg


def intercap_object_name(path_or_id: str | Path | int) -> str:
    """Object name from a res.pkl path (its ``{obj:02d}`` folder) or from an id 1..10."""
    if isinstance(path_or_id, (int, np.integer)):
        obj_id = int(path_or_id)
    elif isinstance(path_or_id, str) and path_or_id.isdigit():
        obj_id = int(path_or_id)
    else:
        obj_id = int(intercap_path_ids(path_or_id)[1])
    if not 1 <= obj_id <= len(INTERCAP_OBJECTS):
        raise DataFormatError(f"{path_or_id}: InterCap object id must be 1..{len(INTERCAP_OBJECTS)}, got {obj_id}")
    return INTERCAP_OBJECTS[obj_id - 1]


def intercap_object_mesh(path: str | Path, objects_dir: str | Path | None = None) -> Path:
    """The object mesh of a res.pkl: ``{objects_dir}/{obj:02d}.ply``, objects_dir default
    ``<root>/objs`` (``<root>`` holds ``Res/``). Not checked for existence."""
    path = Path(path)
    _, obj, _ = intercap_path_ids(path)
    objects_dir = Path(objects_dir) if objects_dir is not None else path.parents[4] / "objs"
    return objects_dir / f"{obj}.ply"
