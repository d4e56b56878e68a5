"""MP4 videos of hand and object meshes over time: panels side by side, one frame of the
video per frame of the sequence, drawn with matplotlib (headless, flat-shaded like
:mod:`pipeline.hand.render`) and encoded with imageio's ffmpeg plugin (H.264, yuv420p, so
every player opens it).

A panel of one video frame is ``(title, vertices (V,3) metres, faces (F,3), face colours
(F,3) in [0, 1])``; every frame of a video has the same panels in the same order.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import matplotlib

matplotlib.use("Agg")
import imageio.v2 as imageio  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from pipeline.atomic import atomic_path  # noqa: E402
from pipeline.hand.render import shade_faces, view_direction  # noqa: E402

Panel = tuple[str, np.ndarray, np.ndarray, np.ndarray]


class PanelFigure:
    """A reusable figure of ``panels`` 3-D axes in a row, each framed on a fixed cube
    (``box``: (2,3) lower and upper corner, metres, the union of what the video shows), seen
    from ``view`` (elevation, azimuth) in degrees with y up. :meth:`draw` returns one RGB
    image (H,W,3) uint8; H and W are multiples of 16 (what H.264 encoders want)."""

    def __init__(self, panels: int, box: np.ndarray, view: tuple[float, float] = (30.0, -60.0),
                 panel_inches: float = 3.2, dpi: int = 100):
        width = int(round(max(panel_inches * panels, 5.0) * dpi / 16)) * 16
        height = int(round((panel_inches + 0.6) * dpi / 16)) * 16
        self.fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        self.view_dir = view_direction(*view)
        light = self.view_dir + np.array([0.0, 0.0, 0.3])
        self.light = light / np.linalg.norm(light)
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
        self.caption = self.fig.text(0.01, 0.01, "", fontsize=8, va="bottom", family="monospace")
        self.titles = [self.fig.text((i + 0.5) / panels, 0.97, "", fontsize=9, ha="center", va="top")
                       for i in range(panels)]
        self.collections: list = []

    def draw(self, panels: Sequence[Panel], caption: str = "") -> np.ndarray:
        """The image of one frame: each panel's mesh in its axes (far faces first), its title
        above it and ``caption`` in the top-left corner -> (H,W,3) uint8."""
        if len(panels) != len(self.axes):
            raise ValueError(f"{len(panels)} panels for a figure of {len(self.axes)}")
        for coll in self.collections:
            coll.remove()
        self.collections = []
        for ax, label, (title, v, f, colours) in zip(self.axes, self.titles, panels):
            order = np.argsort((v[f].mean(1) - self.centre) @ self.view_dir)
            coll = Poly3DCollection(v[f[order]], facecolors=shade_faces(v, f[order], self.light, colours[order]),
                                    edgecolors="none", linewidths=0.0)
            ax.add_collection3d(coll)
            self.collections.append(coll)
            label.set_text(title)
        self.caption.set_text(caption)
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        plt.close(self.fig)


def write_mp4(images: Iterable[np.ndarray], out: str | Path, fps: float) -> Path:
    """Encode RGB images (H,W,3) uint8, all of one size, as an H.264 MP4 at ``fps``, written
    atomically (a killed run leaves no partial video under ``out``)."""
    out = Path(out)
    with atomic_path(out) as tmp:
        writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=16, quality=7,
                                    ffmpeg_log_level="error")
        try:
            count = 0
            for image in images:
                writer.append_data(np.ascontiguousarray(image))
                count += 1
        finally:
            writer.close()
        if count == 0:
            raise ValueError(f"{out}: no frames to encode")
    return out


def render_video(frames: Iterable[tuple[Sequence[Panel], str]], out: str | Path, fps: float, box: np.ndarray,
                 panels: int, view: tuple[float, float] = (30.0, -60.0)) -> Path:
    """An MP4 of ``frames`` (per frame: its panels and a caption) -> ``out``; ``box`` (2,3)
    metres frames every panel the same way for the whole video (see :class:`PanelFigure`)."""
    figure = PanelFigure(panels, box, view)
    try:
        return write_mp4((figure.draw(p, caption) for p, caption in frames), out, fps)
    finally:
        figure.close()
