"""``gears bench render``: seconds a video frame of hand-and-object panels takes to draw.

The scene needs no data beyond a hand model: the hand in a few grasp poses beside a sphere
of about 5k faces (a library object's size), ``panels`` of them side by side, as
``clip_video`` draws them. Timed in the same run, frames alternating: the pipeline's renderer
(:class:`pipeline.hand.video.PanelFigure`, Pillow) and the reference, matplotlib's 3-D axes
with one Poly3DCollection per panel in the same painter's order (how the videos were drawn
before).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

METHODS = ("matplotlib", "pipeline")


class MatplotlibFigure:
    """The reference: panels of matplotlib 3-D axes on a fixed cube, flat-shaded faces in
    painter's order (:meth:`draw` -> (H,W,3) uint8), the figure reused between frames."""

    def __init__(self, panels: int, box: np.ndarray, view: tuple[float, float] = (30.0, -60.0)):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from pipeline.hand.raster import light_direction, view_direction

        self.plt = plt
        self.fig = plt.figure(figsize=(3.2 * panels, 3.8), dpi=100)
        self.view_dir, self.light = view_direction(*view), light_direction(*view)
        box = np.asarray(box, dtype=np.float64)
        self.centre = box.mean(0)
        half = float((box[1] - box[0]).max()) / 2
        self.axes = []
        for i in range(panels):
            ax = self.fig.add_axes((i / panels, 0.04, 1.0 / panels, 0.8), projection="3d")
            for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), self.centre):
                setter(c - half, c + half)
            ax.set_box_aspect((1, 1, 1), zoom=1.5)
            ax.view_init(elev=view[0], azim=view[1], vertical_axis="y")
            ax.set_axis_off()
            self.axes.append(ax)
        self.collections: list = []

    def draw(self, panels, caption: str = "") -> np.ndarray:
        """One frame's image (the caption is not drawn: the reference times the meshes)."""
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        from pipeline.hand.raster import shade_faces

        for coll in self.collections:
            coll.remove()
        self.collections = []
        for ax, (_, v, f, colours) in zip(self.axes, panels):
            order = np.argsort((v[f].mean(1) - self.centre) @ self.view_dir)
            coll = Poly3DCollection(v[f[order]], facecolors=shade_faces(v, f[order], self.light, colours[order]),
                                    edgecolors="none", linewidths=0.0)
            ax.add_collection3d(coll)
            self.collections.append(coll)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.plt.close(self.fig)


def scene(hand_path: str | Path, frames: int, panels: int) -> tuple[list, np.ndarray]:
    """``frames`` frames of ``panels`` panels (title, vertices, faces, face colours) of the hand
    in grasp poses beside a sphere, and the box (2,3) that frames them all."""
    import torch
    import trimesh

    from pipeline.hand.layer import HandModel
    from pipeline.hand.model_file import read_hand_model
    from pipeline.hand.render import hand_and_object

    hand = HandModel(read_hand_model(hand_path), dtype=torch.float64)
    rng = np.random.default_rng(0)
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.04)        # 5,120 faces
    faces = hand.faces.numpy()
    out, every = [], []
    for t in range(frames):
        row = []
        for p in range(panels):
            pose = torch.as_tensor(rng.normal(0.0, 0.3, (1, 45)))
            with torch.no_grad():
                v = hand(torch.zeros((1, 3), dtype=torch.float64), pose).vertices[0].numpy()
            centre = np.asarray(ball.vertices) + v.mean(0) + [0.0, -0.05, 0.02] + 0.002 * t
            row.append((f"panel {p}", *hand_and_object(v, faces, centre, np.asarray(ball.faces))))
            every.append(row[-1][1])
        out.append(row)
    points = np.concatenate(every)
    return out, np.stack([points.min(0), points.max(0)])


def run_render_bench(hand_path: str | Path, frames: int = 10, panels: int = 3, repeats: int = 3) -> dict[str, list[float]]:
    """Seconds a frame of each method, ``repeats`` passes over ``frames`` frames with the two
    methods in turn; prints the medians and their ratio."""
    from pipeline.hand.video import PanelFigure

    frames_list, box = scene(hand_path, frames, panels)
    faces = sum(len(f) for _, _, f, _ in frames_list[0])
    figures = {"matplotlib": MatplotlibFigure(panels, box), "pipeline": PanelFigure(panels, box)}
    seconds: dict[str, list[float]] = {m: [] for m in METHODS}
    for method in METHODS:                      # warm-up: first draws build fonts and caches
        figures[method].draw(frames_list[0], "caption")
    for _ in range(repeats):
        for method in METHODS:
            fig = figures[method]
            start = time.perf_counter()
            for row in frames_list:
                fig.draw(row, "caption")
            seconds[method].append((time.perf_counter() - start) / len(frames_list))
    figures["matplotlib"].close()
    med = {m: statistics.median(s) for m, s in seconds.items()}
    print(f"a frame of {panels} hand-and-object panels ({faces} faces), median of {repeats} passes over {frames} frames:")
    for m in METHODS:
        print(f"  {m:10s} {med[m] * 1e3:7.1f} ms  (passes: {', '.join(f'{s * 1e3:.1f}' for s in seconds[m])})")
    print(f"  pipeline / matplotlib: {med['pipeline'] / med['matplotlib']:.2f}x")
    return seconds
