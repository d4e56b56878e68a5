"""Still renders of hand (and object) meshes: panels side by side, one row per view,
flat-shaded by :mod:`pipeline.hand.raster`, written as PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image

from pipeline.atomic import atomic_path
from pipeline.hand.raster import Camera, canvas, draw_mesh, draw_text, finish, light_direction

SKIN = np.array([0.90, 0.72, 0.60])           # hand faces
OBJECT_COLOUR = np.array([0.55, 0.65, 0.80])  # object faces (no contact)
MARKER = (31, 119, 180)                       # points drawn over the meshes (matplotlib's tab:blue)

STILL_PIXELS = 352   # side of a still's square panel
TITLE_PIXELS = 28    # band at the top of each panel (the first row's hold the titles)
SUPERSAMPLE = 2      # stills are drawn at twice the size and averaged down (smooth edges)


def hand_and_object(hand_v: np.ndarray, hand_f: np.ndarray, obj_v: np.ndarray, obj_f: np.ndarray,
                    obj_colours: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One mesh of a hand (V,3), (F,3) and an object (N,3), (M,3), same frame: (vertices
    (V+N,3), faces (F+M,3), face colours (F+M,3)): the hand in SKIN, the object in
    ``obj_colours`` (M,3) (default OBJECT_COLOUR)."""
    colours = np.concatenate([np.tile(SKIN, (len(hand_f), 1)),
                              np.tile(OBJECT_COLOUR, (len(obj_f), 1)) if obj_colours is None else obj_colours])
    return np.concatenate([hand_v, obj_v]), np.concatenate([hand_f, obj_f + len(hand_v)]), colours


def render_meshes(panels: Sequence[tuple[str, np.ndarray, np.ndarray]], out: str | Path,
                  views: Sequence[tuple[float, float]] = ((-60.0, -120.0), (60.0, -60.0)),
                  points: Sequence[np.ndarray | None] | None = None, shared_box: bool = False) -> Path:
    """Draw meshes side by side, one row per view, and write a PNG atomically.

    panels: (title, vertices (V,3) metres, faces (F,3)[, face colours (F,3)]; default SKIN);
    views: (elevation, azimuth) in degrees, one row each; points: optional (K,3) markers
    per panel, drawn over its mesh; shared_box: every panel shows the same box (the union
    of all panels' bounds), so the frames of a sequence show its motion, instead of each
    panel framing its own mesh.
    """
    out = Path(out)
    n, s, size = len(panels), SUPERSAMPLE, STILL_PIXELS
    # each panel's framed box and face colours, the same for every view row
    if shared_box:
        every = np.concatenate([p[1] for p in panels])
        boxes = [np.stack([every.min(0), every.max(0)])] * n
    else:
        boxes = [np.stack([p[1].min(0), p[1].max(0)]) for p in panels]
    colours = [p[3] if len(p) > 3 else np.tile(SKIN, (len(p[2]), 1)) for p in panels]
    image, draw = canvas(size * n, size * len(views), s)
    inner = size - TITLE_PIXELS  # the mesh's square under the band
    for row, view in enumerate(views):
        light = light_direction(*view)
        for col, panel in enumerate(panels):
            title, v, f = panel[:3]
            camera = Camera.framing(boxes[col], view, inner)
            offset = (col * size + TITLE_PIXELS / 2, row * size + TITLE_PIXELS)
            draw_mesh(draw, camera, v, f, colours[col], light, offset, s)
            if points is not None and points[col] is not None and len(points[col]):
                xy, _ = camera.project(points[col])
                for x, y in ((xy + offset) * s).tolist():
                    draw.ellipse((x - 1.5 * s, y - 1.5 * s, x + 1.5 * s, y + 1.5 * s), fill=MARKER)
            if row == 0:
                draw_text(draw, ((col + 0.5) * size, 6), title, 14, anchor="ma", supersample=s)
    pixels = finish(image, s)
    with atomic_path(out) as tmp:
        Image.fromarray(pixels).save(tmp, format="PNG")
    return out
