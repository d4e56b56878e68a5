"""What people watch: a hand-object clip (:class:`Clip`) — one object moving along its
trajectory and one or more hands over the same frames (ground truth, the full model, the
initializer, the baselines, a user's prediction) — with its per-frame contact maps and
metrics (:func:`clip_contacts`). ``gears view`` shows clips in the browser and the evaluate
stage and ``gears predict --video`` encode them as MP4 (:func:`clip_video`).

Clips come from what the project writes:

- :func:`clip_from_prediction`: a ``gears predict`` output directory (its hands.npz holds the
  object mesh and trajectory it was given, see :mod:`model.predict_io`);
- :func:`clip_from_split`: a segment of the evaluate stage (data/frames + data/fits/{split}.parquet):
  the ground truth and every fitted variant, in the frames cache's canonical right-hand world
  (a left-hand take is shown mirrored, as it is scored).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from model.predictions import (VARIANTS, fitted_hand, read_segment, read_variant_table, segment_object_mesh,
                               split_sequences)
from model.scoring import ground_truth_hand
from pipeline.data.feature_cache import CacheError
from pipeline.data.records import DataFormatError
from pipeline.data.user_files import checked_array, load_npz, read_hand_sequence
from pipeline.evaluation.metrics import CONTACT_THRESHOLD, ObjectGeometry, contact_iou_pct, hand_object_metrics
from pipeline.geometry.object_frame import to_object_frame
from pipeline.hand.layer import HandModel
from pipeline.hand.model_file import HandModelData
from pipeline.hand.render import OBJECT_COLOUR, hand_and_object
from pipeline.hand.video import render_video

TRUTH = "ground truth"
PREDICTION = "prediction"
# object vertex colours by contact class (CONTACT_NONE, _PREDICTED, _TRUE, _BOTH)
CONTACT_NONE, CONTACT_PREDICTED, CONTACT_TRUE, CONTACT_BOTH = 0, 1, 2, 3
CONTACT_COLOURS = np.array([OBJECT_COLOUR,          # no contact: blue-grey
                            [0.95, 0.55, 0.10],    # predicted only: orange
                            [0.20, 0.70, 0.30],    # true only: green
                            [0.85, 0.10, 0.45]])   # both: magenta
CONTACT_LABELS = ("none", "predicted only", "true only", "both")


@dataclass(frozen=True)
class Clip:
    """One object and its hands over T frames, world frame, metres.

    object_vertices (N,3) and object_faces (M,3): the mesh in its own frame; object_rot
    (T,3,3), object_transl (T,3): its vertices at frame t are ``R_t v + t_t``; hand_faces
    (F,3); hands: label -> vertices (T,V,3), in display order (the ground truth, when there
    is one, under :data:`TRUTH`, first); joints: label -> (T,21,3) for the same labels.
    """

    name: str
    fps: float
    object_vertices: np.ndarray
    object_faces: np.ndarray
    object_rot: np.ndarray
    object_transl: np.ndarray
    hand_faces: np.ndarray
    hands: dict[str, np.ndarray]
    joints: dict[str, np.ndarray]

    @property
    def num_frames(self) -> int:
        return len(self.object_transl)

    @property
    def truth(self) -> str | None:
        """The ground truth's label, or None for a clip without one (a user's prediction)."""
        return TRUTH if TRUTH in self.hands else None

    def object_at(self, t: int) -> np.ndarray:
        """The object's vertices (N,3) at frame t, world frame."""
        return self.object_vertices @ self.object_rot[t].T + self.object_transl[t]

    def bounds(self) -> np.ndarray:
        """(2,3) lower and upper corner of everything the clip shows over all frames."""
        obj = np.einsum("tij,nj->tni", self.object_rot, self.object_vertices) + self.object_transl[:, None]
        every = np.concatenate([obj.reshape(-1, 3)] + [v.reshape(-1, 3) for v in self.hands.values()])
        return np.stack([every.min(0), every.max(0)])


@dataclass(frozen=True)
class HandContacts:
    """Per frame of one hand of a clip: contacts (T,N) bool on the object's vertices
    (:func:`pipeline.evaluation.metrics.contact_maps`: inside the hand or within 2 mm of it),
    pd_mm (T,) penetration depth, ciou_pct (T,) contact IoU against the clip's ground truth
    (NaN where the truth has no contact; all NaN in a clip without truth), classes (T,N)
    uint8: CONTACT_NONE / _PREDICTED / _TRUE / _BOTH of this hand against the truth (the
    truth's own: CONTACT_TRUE where it touches)."""

    contacts: np.ndarray
    pd_mm: np.ndarray
    ciou_pct: np.ndarray
    classes: np.ndarray


def clip_contacts(clip: Clip, threshold: float = CONTACT_THRESHOLD) -> dict[str, HandContacts]:
    """:class:`HandContacts` of every hand of ``clip`` (same labels, same order)."""
    import trimesh

    obj = ObjectGeometry.from_mesh(trimesh.Trimesh(clip.object_vertices, clip.object_faces, process=False))
    maps = {}
    for label, verts in clip.hands.items():
        local = to_object_frame(verts, clip.object_rot, clip.object_transl)
        res = hand_object_metrics(obj, local, clip.hand_faces, contacts=True, iv_pitch=None, threshold=threshold)
        maps[label] = (res.contacts, res.pd_mm)
    truth = maps[clip.truth][0] if clip.truth else None
    out = {}
    for label, (contacts, pd_mm) in maps.items():
        if truth is None:
            ciou = np.full(clip.num_frames, np.nan)
            classes = np.where(contacts, CONTACT_PREDICTED, CONTACT_NONE).astype(np.uint8)
        else:
            ciou = contact_iou_pct(contacts, truth)[1]
            classes = contact_classes(contacts & (label != clip.truth), truth)
        out[label] = HandContacts(contacts, pd_mm, ciou, classes)
    return out


def contact_classes(predicted: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Contact class per object vertex: predicted, true (...,N) bool -> (...,N) uint8,
    CONTACT_NONE, CONTACT_PREDICTED (predicted only), CONTACT_TRUE (true only) or CONTACT_BOTH."""
    return (predicted.astype(np.uint8) * CONTACT_PREDICTED + true.astype(np.uint8) * CONTACT_TRUE).astype(np.uint8)


class ClipInputError(DataFormatError):
    """A prediction directory or split segment that cannot be shown."""


def clip_from_prediction(out_dir: str | Path, truth: str | Path | None = None) -> Clip:
    """The clip of a ``gears predict`` output directory: the object along its trajectory and
    the predicted hand (label :data:`PREDICTION`), world frame of the input; ``truth``: an
    npz of the true hand on the same frames (vertices (T,V,3), joints (T,21,3), as
    ``gears evaluate --gt`` reads it), shown first under :data:`TRUTH`."""
    path = Path(out_dir) / "hands.npz"
    if not path.is_file():
        raise ClipInputError(f"{path}: not found (is {out_dir} a gears predict output directory?)")
    data = load_npz(path)
    if "object_vertices" not in data:
        raise ClipInputError(f"{path}: holds no object mesh and trajectory (written by an older gears predict; "
                             f"run gears predict again)")
    verts = checked_array(data, "vertices", path, (None, None, 3))
    t = len(verts)
    joints = checked_array(data, "joints", path, (t, 21, 3))
    faces = np.asarray(checked_array(data, "faces", path, (None, 3)), dtype=np.int64)
    obj_v = checked_array(data, "object_vertices", path, (None, 3))
    obj_f = np.asarray(checked_array(data, "object_faces", path, (None, 3)), dtype=np.int64)
    rot = checked_array(data, "object_rot", path, (t, 3, 3))
    transl = checked_array(data, "object_transl", path, (t, 3))
    if faces.size and faces.max() >= verts.shape[1] or obj_f.size and obj_f.max() >= len(obj_v):
        raise ClipInputError(f"{path}: faces index vertices that are not there")
    fps = float(checked_array(data, "fps", path, ()))
    name = str(data["object_name"]) if "object_name" in data else Path(out_dir).name
    hands, hand_joints = {}, {}
    if truth is not None:
        true_v, true_j, _ = read_hand_sequence(truth, frames=t, vertices=verts.shape[1])
        hands[TRUTH], hand_joints[TRUTH] = true_v.astype(np.float64), true_j.astype(np.float64)
    hands[PREDICTION], hand_joints[PREDICTION] = verts.astype(np.float64), joints.astype(np.float64)
    return Clip(name, fps, obj_v.astype(np.float64), obj_f, rot.astype(np.float64), transl.astype(np.float64), faces,
                hands, hand_joints)


def split_segments(frames_dir: str | Path, split: str) -> pd.DataFrame:
    """The segments of ``split`` a viewer lists: columns sequence, object, take (the record
    name), side, frames; in name order."""
    seqs = split_sequences(Path(frames_dir), split)
    return seqs[["sequence", "object", "record", "side", "frames"]].rename(columns={"record": "take"})


def clip_from_split(hand_data: HandModelData, frames_dir: str | Path, fits_path: str | Path, split: str,
                    sequence: str, fps: float, variants: tuple[str, ...] = VARIANTS) -> Clip:
    """The clip of one evaluate segment: the ground truth (:data:`TRUTH`) and each of
    ``variants`` present in ``fits_path`` (data/fits/{split}.parquet), in the canonical
    right-hand world the segment is scored in; ``fps``: the frames cache's rate (frames.fps)."""
    frames_dir = Path(frames_dir)
    seqs = split_sequences(frames_dir, split)
    match = seqs[seqs["sequence"] == sequence]
    if match.empty:
        raise ClipInputError(f"{frames_dir}: split {split} has no segment {sequence}")
    seq = match.iloc[0]
    seg = read_segment(frames_dir, seq)
    mesh = segment_object_mesh(frames_dir, str(seq["object"]), bool(seq["mirrored"]))
    gt_v, gt_j = ground_truth_hand(hand_data, seq["hand_template"], seg.global_orient, seg.hand_pose, seg.transl)
    hands, joints = {TRUTH: gt_v}, {TRUTH: gt_j}
    fits = read_variant_table(fits_path, "fits")
    fits = fits[fits["sequence"] == sequence].set_index("variant")
    hand = HandModel(hand_data, dtype=torch.float64)
    for variant in variants:
        if variant in fits.index:
            hands[variant], joints[variant] = fitted_hand(hand, fits.loc[variant])
    if len(hands) == 1:
        raise CacheError(f"{fits_path}: no fit of {sequence} (rerun fit_mano)")
    return Clip(sequence, float(fps), np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64),
                seg.scene.object_rot, seg.scene.object_transl, np.asarray(hand_data.faces, np.int64), hands, joints)


def face_classes(classes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Contact class per object face: vertex classes (...,N) uint8, faces (M,3) -> (...,M)
    uint8, the strongest class among the face's vertices (both > true > predicted > none)."""
    return classes[..., faces].max(-1)


def object_face_colours(classes: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-face RGB (M,3) of an object from its vertices' contact classes (N,) uint8
    (:func:`face_classes`, coloured by :data:`CONTACT_COLOURS`)."""
    return CONTACT_COLOURS[face_classes(classes, faces)]


def clip_video(clip: Clip, out: str | Path, labels: tuple[str, ...] | None = None,
               contacts: dict[str, HandContacts] | None = None, stride: int | None = None) -> Path:
    """An MP4 of ``clip``: one panel per hand of ``labels`` (default: all, in order) beside
    each other, each with the object in its contact colours (:data:`CONTACT_COLOURS`), the
    frame's PD and C-IoU in its title and a frame counter; every ``stride``-th frame, played
    at ``fps / stride`` (real time); stride None: the one nearest 30 frames per second."""
    stride = stride or max(1, int(round(clip.fps / 30.0)))
    labels = tuple(labels or clip.hands)
    contacts = contacts or clip_contacts(clip)

    legend = "orange predicted, green true, magenta both" if clip.truth else "orange contact"

    def frames():
        n = clip.num_frames
        for t in range(0, n, stride):
            obj = clip.object_at(t)
            panels = []
            for label in labels:
                c = contacts[label]
                title = f"{label}\nPD {c.pd_mm[t]:.1f} mm" + (
                    f"  C-IoU {c.ciou_pct[t]:.0f} %" if label != clip.truth and np.isfinite(c.ciou_pct[t]) else "")
                panels.append((title, *hand_and_object(clip.hands[label][t], clip.hand_faces, obj, clip.object_faces,
                                                       object_face_colours(c.classes[t], clip.object_faces))))
            yield panels, f"{clip.name}  frame {t + 1:4d}/{n}\nobject: {legend}"

    return render_video(frames(), out, clip.fps / stride, clip.bounds(), len(labels))
