"""The 3-D scene of one clip in a viser server: per hand a panel (the hand mesh and a copy of
the object in that hand's contact colours), laid out side by side or overlaid.

Everything a frame needs is computed once when the scene is made (:class:`ClipFrames`); a
frame change only assigns arrays to the existing handles: the hands' vertices, the object's
pose (its mesh stays in its own frame) and which object faces each contact colour draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser
import viser.transforms as tf

from model.clips import CONTACT_COLOURS, CONTACT_LABELS, Clip, HandContacts, face_classes
from pipeline.hand.render import SKIN

SIDE_BY_SIDE, OVERLAID = "side by side", "overlaid"
LAYOUTS = (SIDE_BY_SIDE, OVERLAID)
# hand tints when overlaid, in the clip's hand order (the first, the truth when there is one, in skin)
TINTS = np.array([SKIN, [0.95, 0.88, 0.30], [0.35, 0.82, 0.90], [0.80, 0.80, 0.80], [0.55, 0.35, 0.25]])
TINT_NAMES = ("skin", "yellow", "cyan", "grey", "brown")
TRUTH_OPACITY = 0.45    # overlaid, the ground truth is a ghost the fits show through
_NO_FACES = np.zeros((1, 3), np.uint32)   # one degenerate triangle: draws nothing


def rgb(colour: np.ndarray) -> tuple[int, int, int]:
    """An RGB colour in [0, 1] (3,) as viser's 0-255 integers."""
    return tuple(int(round(255 * float(c))) for c in colour)


def panel_offsets(count: int, step: float) -> np.ndarray:
    """x offsets (count,) of ``count`` panels ``step`` apart, centred on 0 (metres)."""
    return (np.arange(count) - (count - 1) / 2.0) * step


@dataclass(frozen=True)
class ClipFrames:
    """A clip's per-frame arrays as the scene sends them: hands label -> (T,V,3) float32
    vertices; object_wxyz (T,4) and object_position (T,3) the object's pose; face_class label
    -> (T,M) uint8 the contact class of each object face; faces label -> per frame, per
    contact class, the object faces (K,3) uint32 drawn in that class's colour (one degenerate
    face when none); step: the sideways distance between panels (m); lo, hi (3,): the clip's
    bounds (m)."""

    hands: dict[str, np.ndarray]
    object_wxyz: np.ndarray
    object_position: np.ndarray
    faces: dict[str, list[tuple[np.ndarray, ...]]]
    face_class: dict[str, np.ndarray]
    step: float
    lo: np.ndarray
    hi: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return (self.lo + self.hi) / 2

    @property
    def size(self) -> float:
        """The diagonal of the bounds (m)."""
        return float(np.linalg.norm(self.hi - self.lo))

    @classmethod
    def of(cls, clip: Clip, contacts: dict[str, HandContacts]) -> ClipFrames:
        faces = np.asarray(clip.object_faces, np.uint32)
        face_class, per_frame = {}, {}
        for label in clip.hands:
            fc = face_classes(contacts[label].classes, faces)
            face_class[label] = fc
            per_frame[label] = [tuple(faces[row == k] if (row == k).any() else _NO_FACES
                                      for k in range(len(CONTACT_COLOURS))) for row in fc]
        lo, hi = clip.bounds()
        return cls({label: v.astype(np.float32) for label, v in clip.hands.items()},
                   tf.SO3.from_matrix(clip.object_rot).wxyz, clip.object_transl.astype(np.float64),
                   per_frame, face_class, float(1.25 * (hi[0] - lo[0]) + 0.02), lo, hi)


@dataclass
class Panel:
    """The scene handles of one hand: its frame (offset sideways), the hand mesh, the object's
    frame (posed per frame) and its mesh per contact class, and a name label."""

    frame: viser.FrameHandle
    hand: viser.MeshHandle
    object_frame: viser.FrameHandle
    object_parts: tuple[viser.MeshHandle, ...]
    label: viser.LabelHandle


class ClipScene:
    """One clip in ``server``'s scene under ``/clip``; ``show(t)`` draws frame t; the layout,
    the visible hands and (overlaid) whose contacts colour the object are set with
    :meth:`arrange`."""

    def __init__(self, server: viser.ViserServer, clip: Clip, contacts: dict[str, HandContacts]):
        self.server, self.clip, self.contacts = server, clip, contacts
        self.frames = ClipFrames.of(clip, contacts)
        self.labels = tuple(clip.hands)
        self.layout = SIDE_BY_SIDE
        self.visible = set(self.labels)
        self.colour_by = self.labels[0]
        self.frame = 0
        # the face classes each object copy was last sent with
        self._sent_classes = {label: self.frames.face_class[label][0] for label in self.labels}
        verts = np.asarray(clip.object_vertices, np.float32)
        scene = server.scene
        self.panels: dict[str, Panel] = {}
        for i, label in enumerate(self.labels):
            root = f"/clip/{i}"
            frame = scene.add_frame(root, show_axes=False)
            hand = scene.add_mesh_simple(f"{root}/hand", self.frames.hands[label][0], clip.hand_faces,
                                         color=rgb(SKIN), side="double")
            obj_frame = scene.add_frame(f"{root}/object", show_axes=False, wxyz=self.frames.object_wxyz[0],
                                        position=self.frames.object_position[0])
            parts = tuple(scene.add_mesh_simple(f"{root}/object/{name.replace(' ', '_')}", verts, faces,
                                                color=rgb(colour), side="double")
                          for name, colour, faces in zip(CONTACT_LABELS, CONTACT_COLOURS, self.frames.faces[label][0]))
            top = (*self.frames.centre[:2], self.frames.hi[2] + 0.02)
            text = scene.add_label(f"{root}/label", label, position=top, anchor="bottom-center")
            self.panels[label] = Panel(frame, hand, obj_frame, parts, text)
        self.arrange(SIDE_BY_SIDE, self.labels, self.labels[0])

    def shown_objects(self) -> tuple[str, ...]:
        """The labels whose copy of the object is drawn: every visible hand's side by side,
        the colour_by hand's when overlaid."""
        if self.layout == OVERLAID:
            return (self.colour_by,)
        return tuple(label for label in self.labels if label in self.visible)

    def arrange(self, layout: str, visible, colour_by: str) -> None:
        """Lay the panels out (``layout`` one of :data:`LAYOUTS`) with the hands of
        ``visible`` drawn and, overlaid, the object in ``colour_by``'s contact colours."""
        if layout not in LAYOUTS:
            raise ValueError(f"layout {layout!r}: not one of {LAYOUTS}")
        self.layout, self.visible, self.colour_by = layout, set(visible), colour_by
        shown = [label for label in self.labels if label in self.visible]
        offsets = dict(zip(shown, panel_offsets(len(shown), self.frames.step)))
        objects, overlaid = self.shown_objects(), layout == OVERLAID
        with self.server.atomic():
            for i, (label, panel) in enumerate(self.panels.items()):
                panel.frame.position = (0.0 if overlaid else float(offsets.get(label, 0.0)), 0.0, 0.0)
                panel.hand.visible = label in self.visible
                panel.hand.color = rgb(TINTS[i % len(TINTS)] if overlaid else SKIN)
                panel.hand.opacity = TRUTH_OPACITY if overlaid and label == self.clip.truth else None
                for part in panel.object_parts:
                    part.visible = label in objects
                panel.label.visible = not overlaid and label in self.visible
        self.show(self.frame)

    def show(self, t: int) -> None:
        """Draw frame t (0-based) of the drawn hands and object copies."""
        if not 0 <= t < self.clip.num_frames:
            raise ValueError(f"frame {t}: the clip has {self.clip.num_frames}")
        self.frame = t
        fr, objects = self.frames, self.shown_objects()
        with self.server.atomic():
            for label, panel in self.panels.items():
                if label in self.visible:
                    panel.hand.vertices = fr.hands[label][t]
                panel.object_frame.wxyz = fr.object_wxyz[t]
                panel.object_frame.position = fr.object_position[t]
                if label in objects and not np.array_equal(self._sent_classes[label], fr.face_class[label][t]):
                    for part, faces in zip(panel.object_parts, fr.faces[label][t]):
                        part.faces = faces
                    self._sent_classes[label] = fr.face_class[label][t]

    def camera(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, look_at) of a camera in front of the laid-out panels (-y side, z up)."""
        count = 1 if self.layout == OVERLAID else max(1, len(self.visible))
        distance = 0.5 * (self.frames.step * (count - 1) + self.frames.size) + 0.1
        look = self.frames.centre
        return look + np.array([0.0, -distance, 0.45 * distance]), look

    def remove(self) -> None:
        """Take the clip out of the scene."""
        for panel in self.panels.values():
            panel.frame.remove()
