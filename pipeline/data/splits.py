"""GRAB's official object split (used by GEARS and TOCH) and object naming."""

from __future__ import annotations

TEST_OBJECTS = ("mug", "wineglass", "camera", "binoculars", "fryingpan", "toothpaste")
VAL_OBJECTS = ("apple", "toothbrush", "elephant", "hand")


def object_split(name: str) -> str:
    """'test', 'val' or 'train' for an object name (any object not held out is train)."""
    if name in TEST_OBJECTS:
        return "test"
    if name in VAL_OBJECTS:
        return "val"
    return "train"


def object_name_from_stem(stem: str) -> str:
    """GRAB's object name of a sequence file stem: the part before the first '_'."""
    return stem.split("_", 1)[0]
