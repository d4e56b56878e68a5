"""Headless matplotlib renders of hand meshes (flat-shaded, one panel per mesh)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from pipeline.atomic import atomic_path  # noqa: E402

SKIN = np.array([0.90, 0.72, 0.60])           # hand faces
OBJECT_COLOUR = np.array([0.55, 0.65, 0.80])  # object faces (no contact)


def shade_faces(vertices: np.ndarray, faces: np.ndarray, light: np.ndarray,
                base: np.ndarray | None = None) -> np.ndarray:
    """Per-face RGB (F,3) from Lambert shading of a unit ``light`` direction (3,); base:
    per-face colours (F,3) (default skin)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    lambert = np.clip(n @ light, 0.0, 1.0)
    colour = SKIN[None] if base is None else base
    return np.clip(colour * (0.35 + 0.65 * lambert[:, None]), 0, 1)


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

    panels: (title, vertices (V,3) metres, faces (F,3)[, face colours (F,3)]); views:
    (elevation, azimuth) in degrees, one row each; points: optional (K,3) markers per panel;
    shared_box: every panel shows the same cube (the union of all panels' bounds), so the
    frames of a sequence show its motion, instead of each panel framing its own mesh.
    """
    out = Path(out)
    n = len(panels)
    every = np.concatenate([p[1] for p in panels]) if shared_box else None
    fig = plt.figure(figsize=(3.2 * n, 3.2 * len(views)), dpi=110)
    for row, (elev, azim) in enumerate(views):
        for col, panel in enumerate(panels):
            title, v, f = panel[:3]
            base = panel[3] if len(panel) > 3 else None
            ax = fig.add_subplot(len(views), n, row * n + col + 1, projection="3d")
            view_dir = view_direction(elev, azim)
            light = view_dir + np.array([0.0, 0.0, 0.3])
            light /= np.linalg.norm(light)
            box = every if shared_box else v
            centre = (box.max(0) + box.min(0)) / 2
            # painter's order: far faces first
            depth = (v[f].mean(1) - centre) @ view_dir
            order = np.argsort(depth)
            coll = Poly3DCollection(v[f[order]], facecolors=shade_faces(v, f[order], light,
                                                                        None if base is None else base[order]),
                                    edgecolors=(0, 0, 0, 0.06), linewidths=0.2)
            ax.add_collection3d(coll)
            if points is not None and points[col] is not None:
                p = points[col]
                ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=6, c="tab:blue", depthshade=False)
            half = (box.max(0) - box.min(0)).max() / 2
            for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
                setter(c - half, c + half)
            ax.set_box_aspect((1, 1, 1))
            ax.view_init(elev=elev, azim=azim, vertical_axis="y")
            ax.set_axis_off()
            if row == 0:
                ax.set_title(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out


def view_direction(elev: float, azim: float) -> np.ndarray:
    """Unit vector from the scene toward the camera for matplotlib's y-up view angles."""
    e, a = np.deg2rad(elev), np.deg2rad(azim)
    # with vertical_axis="y", matplotlib maps (x, y, z) -> (z, x, y) before its z-up camera
    zx, zy, zz = np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)
    return np.array([zy, zz, zx])
