"""MP4 videos of hand and object meshes over time: panels side by side, one frame of the
video per frame of the sequence, drawn by :mod:`pipeline.hand.raster` (flat-shaded, like
the stills of :mod:`pipeline.hand.render`) and encoded with imageio's ffmpeg plugin (H.264,
yuv420p, so every player opens it).

A panel of one video frame is ``(title, vertices (V,3) metres, faces (F,3), face colours
(F,3) in [0, 1])``; every frame of a video has the same panels in the same order.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import imageio.v2 as imageio
import numpy as np

from pipeline.atomic import atomic_path
from pipeline.hand.raster import Camera, canvas, draw_mesh, draw_text, finish, light_direction

Panel = tuple[str, np.ndarray, np.ndarray, np.ndarray]

PANEL_PIXELS = 320   # side of a panel's square
TITLE_PIXELS = 40    # band above the panels: two lines of title
CAPTION_PIXELS = 40  # band below them: two lines of caption
MIN_WIDTH = 480      # a one-panel video still has room for its caption


class PanelFigure:
    """Frames of ``panels`` square panels in a row, each framed on a fixed box (``box``:
    (2,3) lower and upper corner, metres, the union of what the video shows), seen from
    ``view`` (elevation, azimuth) in degrees with y up. :meth:`draw` returns one RGB image
    (H,W,3) uint8; H and W are multiples of 16 (what H.264 encoders want)."""

    def __init__(self, panels: int, box: np.ndarray, view: tuple[float, float] = (30.0, -60.0),
                 panel_pixels: int = PANEL_PIXELS):
        self.panels = panels
        self.panel_pixels = panel_pixels
        self.width = -(-max(panel_pixels * panels, MIN_WIDTH) // 16) * 16
        self.height = -(-(TITLE_PIXELS + panel_pixels + CAPTION_PIXELS) // 16) * 16
        self.camera = Camera.framing(box, view, panel_pixels)
        self.light = light_direction(*view)
        self.left = (self.width - panel_pixels * panels) / 2

    def draw(self, panels: Sequence[Panel], caption: str = "") -> np.ndarray:
        """The image of one frame: each panel's mesh in its square (far faces first), its
        title above it and ``caption`` below the row, left -> (H,W,3) uint8."""
        if len(panels) != self.panels:
            raise ValueError(f"{len(panels)} panels for a figure of {self.panels}")
        image, draw = canvas(self.width, self.height)
        for i, (title, v, f, colours) in enumerate(panels):
            x0 = self.left + i * self.panel_pixels
            draw_mesh(draw, self.camera, v, f, colours, self.light, (x0, TITLE_PIXELS))
            draw_text(draw, (x0 + self.panel_pixels / 2, 4), title, 13, anchor="ma")
        draw_text(draw, (6, self.height - CAPTION_PIXELS + 6), caption, 12)
        return finish(image)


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
    return write_mp4((figure.draw(p, caption) for p, caption in frames), out, fps)
