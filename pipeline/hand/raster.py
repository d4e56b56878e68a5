"""Flat-shaded software renders of triangle meshes (Pillow), for the stills and the videos.

An orthographic camera looks at a box of the scene from (elevation, azimuth) with y up; the
triangles turned toward it are filled in painter's order (far faces first) with their
Lambert-shaded colours by Pillow's polygon fill, one call a triangle. A frame of three
hand-and-object panels takes about 0.05 s against 0.33 s with matplotlib's 3-D axes
(docs/experiments.md). Text is Pillow's embedded scalable font (no system fonts needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

BACKGROUND = (255, 255, 255)
AMBIENT = 0.35  # share of a face's colour it keeps facing away from the light


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products (...,3) x (3,) or (...,3) written out as products and sums, so
    the pictures are the same bytes on every CPU (BLAS kernels order their sums by CPU)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def view_direction(elev: float, azim: float) -> np.ndarray:
    """Unit vector (3,) from the scene toward the camera for matplotlib's y-up view angles
    (degrees): elev 0, azim 0 sees the scene from +z; elev 90 from above (+y)."""
    e, a = math.radians(elev), math.radians(azim)
    # matplotlib's y-up convention: its z-up camera angles applied to (z, x, y)
    zx, zy, zz = math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)
    return np.array([zy, zz, zx])


def camera_basis(elev: float, azim: float) -> np.ndarray:
    """Rows (3,3): the screen's right, its up and the direction toward the camera
    (:func:`view_direction`), an orthonormal right-handed frame with up in the plane of y."""
    toward = view_direction(elev, azim)
    right = np.cross([0.0, 1.0, 0.0], toward)
    norm = math.sqrt(float(_dot(right, right)))
    right = np.array([1.0, 0.0, 0.0]) if norm < 1e-9 else right / norm  # looking straight down or up
    return np.stack([right, np.cross(toward, right), toward])


def light_direction(elev: float, azim: float) -> np.ndarray:
    """Unit light direction (3,): from the camera, raised a little toward +z."""
    light = view_direction(elev, azim) + np.array([0.0, 0.0, 0.3])
    return light / math.sqrt(float(_dot(light, light)))


def shade_faces(vertices: np.ndarray, faces: np.ndarray, light: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Per-face RGB (F,3) in [0, 1]: Lambert shading of faces (F,3) of vertices (V,3) by a
    unit ``light`` (3,), base colours (F,3) or (3,) in [0, 1]; a face keeps AMBIENT of its
    colour facing away from the light (normals from the faces' winding)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.sqrt(_dot(n, n))[:, None] + 1e-12
    lambert = np.clip(_dot(n, np.asarray(light, dtype=np.float64)), 0.0, 1.0)
    return np.clip(np.broadcast_to(base, (len(faces), 3)) * (AMBIENT + (1 - AMBIENT) * lambert[:, None]), 0, 1)


@dataclass(frozen=True)
class Camera:
    """Orthographic camera of a square panel of ``size`` pixels: ``basis`` (3,3) rows right,
    up, toward the camera; ``centre`` (3,) metres at the panel's centre; ``scale`` pixels a
    metre."""

    basis: np.ndarray
    centre: np.ndarray
    scale: float
    size: int

    @classmethod
    def framing(cls, box: np.ndarray, view: tuple[float, float], size: int, fill: float = 0.92) -> "Camera":
        """The camera that shows all of ``box`` (2,3) (lower and upper corner, metres) from
        ``view`` (elevation, azimuth degrees): the box's outline on screen, centred, spans
        ``fill`` of the panel in its wider screen direction."""
        box = np.asarray(box, dtype=np.float64)
        centre = box.mean(0)
        half = (box[1] - box[0]) / 2
        basis = camera_basis(*view)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
        reach = max(float(np.abs(np.stack([_dot(corners, basis[0]), _dot(corners, basis[1])])).max()), 1e-6)
        return cls(basis, centre, fill * size / 2 / reach, int(size))

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points (N,3) metres -> (pixel coordinates (N,2), x right and y down from the
        panel's top-left corner; depth (N,) metres toward the camera from the centre)."""
        offset = np.asarray(points, dtype=np.float64) - self.centre
        pixels = np.empty((len(offset), 2))
        pixels[:, 0] = self.size / 2 + self.scale * _dot(offset, self.basis[0])
        pixels[:, 1] = self.size / 2 - self.scale * _dot(offset, self.basis[1])
        return pixels, _dot(offset, self.basis[2])


def draw_mesh(draw: ImageDraw.ImageDraw, camera: Camera, vertices: np.ndarray, faces: np.ndarray,
              colours: np.ndarray, light: np.ndarray, offset: tuple[float, float] = (0.0, 0.0),
              supersample: int = 1) -> None:
    """Fill the faces (F,3) of vertices (V,3) metres, base colours (F,3) in [0, 1], into
    ``draw``'s image: the faces turned toward the camera (a closed mesh wound outward, as
    the hand models and object meshes are, hides the others; an open one, like MANO's
    wrist, shows the background through its hole) in painter's order by face-centre depth
    (far first), Lambert-shaded by ``light`` (3,); the panel's top-left corner at
    ``offset`` pixels, every pixel coordinate times ``supersample``."""
    if len(faces) == 0:
        return
    pixels, depth = camera.project(vertices)
    pixels = (pixels + np.asarray(offset, dtype=np.float64)) * supersample
    tri = pixels[faces]
    # faces turned away from the camera (their outward normal, by the winding, points away)
    # lie behind the mesh's near side; with y down on screen, a face toward the camera runs
    # clockwise, a negative cross product
    cross = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
             - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))
    front = np.flatnonzero(cross < 0)
    faces, colours = faces[front], np.asarray(colours)[front]
    order = np.argsort(depth[faces[:, 0]] + depth[faces[:, 1]] + depth[faces[:, 2]], kind="stable")
    rgb = np.rint(shade_faces(vertices, faces[order], light, colours[order]) * 255).astype(np.int64)
    fills = (rgb[:, 0] | (rgb[:, 1] << 8) | (rgb[:, 2] << 16)).tolist()  # Pillow's 0xBBGGRR ints
    for xy, fill in zip(pixels[faces[order]].reshape(-1, 6).tolist(), fills):
        draw.polygon(xy, fill=fill)


def font(size: int) -> ImageFont.FreeTypeFont:
    """Pillow's embedded scalable font at ``size`` pixels."""
    return ImageFont.load_default(size=size)


def draw_text(draw: ImageDraw.ImageDraw, xy: tuple[float, float], text: str, size: int,
              anchor: str = "la", supersample: int = 1) -> None:
    """Black text (lines split at newlines) at ``xy`` pixels, Pillow ``anchor`` ("la":
    left-top, "ma": centre-top), font ``size`` pixels, coordinates times ``supersample``."""
    draw.multiline_text((xy[0] * supersample, xy[1] * supersample), text, fill=(0, 0, 0),
                        font=font(size * supersample), anchor=anchor, align="center" if anchor[0] == "m" else "left",
                        spacing=2 * supersample)


def canvas(width: int, height: int, supersample: int = 1) -> tuple[Image.Image, ImageDraw.ImageDraw]:
    """A white RGB image of ``width`` x ``height`` pixels (times ``supersample``) and its drawer."""
    image = Image.new("RGB", (width * supersample, height * supersample), BACKGROUND)
    return image, ImageDraw.Draw(image)


def finish(image: Image.Image, supersample: int = 1) -> np.ndarray:
    """The image as (H,W,3) uint8, averaged over ``supersample`` x ``supersample`` blocks
    (antialiased edges) when drawn supersampled."""
    if supersample > 1:
        image = image.reduce(supersample)
    return np.asarray(image, dtype=np.uint8).copy()
