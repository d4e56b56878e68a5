"""Canonicalized frames: from any reader's SequenceRecord to the model's per-frame inputs.

Steps (the published GEARS preprocessing; docs/design.md, "Frames"):
1. resample to ``fps`` (30): linear for translations, SLERP for every rotation, nearest
   frame for contacts (an integer ratio such as GRAB's 120 -> 30 picks every 4th frame);
2. mirror a left hand and its object to the right (x -> -x: ``R -> M R M``, axis-angle
   ``(x,y,z) -> (x,-y,-z)``, points ``p -> M p``; the object's mesh is mirrored in its own
   frame, flagged ``mirrored``);
3. the 21 ground-truth joints from the hand model with the subject's template;
4. interaction segments: frames where the other hand does not touch the object and the
   wrist is within ``max_wrist_distance`` of the object's surface, runs of at least
   ``min_frames``; with ``require_contact`` a run must also contain a frame in which this
   hand touches the object (when the format has contacts) -- without it GRAB-style idle
   hands resting near the object would become training data;
5. per frame: wrist frame (position = joint 0, rotation = MANO global orientation), object
   pose, joints in the wrist's canonical frame ``R_w.T (j - w)``, and the 252-value
   trajectory feature (:func:`pipeline.geometry.trajectory_feature.trajectory_features`).
"""

from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass

import numpy as np
import torch

from pipeline.data.grab import LEFT_HAND_IDS, RIGHT_HAND_IDS
from pipeline.data.records import DataFormatError, SequenceRecord
from pipeline.data.splits import object_split
from pipeline.geometry.mirror import MIRROR
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.resample import lerp_frames, resample_weights, slerp_axis_angle, slerp_matrices
from pipeline.geometry.rotations import axis_angle_to_matrix, mirror_axis_angle, mirror_matrix
from pipeline.geometry.trajectory_feature import nearest_object_points, trajectory_features
from pipeline.hand.joints import JointModel, posed_joints
from pipeline.hand.layer import model_with_template
from pipeline.hand.lbs import blend_shapes
from pipeline.hand.model_file import HandModelData

@dataclass(frozen=True)
class FrameParams:
    fps: float = 30.0
    max_wrist_distance: float = 0.5
    min_frames: int = 30
    require_contact: bool = True
    sides: tuple[str, ...] = ("right", "left")


def resample_record(record: SequenceRecord, fps: float) -> SequenceRecord:
    """The record at ``fps``: frames at times k/fps within the original duration."""
    if record.fps <= 0:
        raise DataFormatError(f"{record.name}: frame rate must be positive, got {record.fps}")
    t_in = record.num_frames
    lo, hi, s, nearest = resample_weights(t_in, record.fps, fps)
    n_out = len(lo)

    def lin(x):
        return lerp_frames(x, lo, hi, s)

    def rot(mats):                                          # (T,...,3,3) -> resampled
        return slerp_matrices(mats, lo, hi, s)

    def aa(x):                                              # axis-angle (T,...,3)
        return slerp_axis_angle(x, lo, hi, s)

    if not s.any():              # an integer ratio: the output frames are input frames
        return dataclasses.replace(record, fps=float(fps), global_orient=record.global_orient[lo],
                                   hand_pose=record.hand_pose[lo], transl=record.transl[lo],
                                   object_rotation=record.object_rotation[lo],
                                   object_translation=record.object_translation[lo],
                                   contact=None if record.contact is None else record.contact[lo],
                                   joints=None if record.joints is None else record.joints[lo])
    return SequenceRecord(
        name=record.name, source=record.source, side=record.side, fps=float(fps),
        global_orient=aa(record.global_orient),
        hand_pose=aa(record.hand_pose.reshape(t_in, 15, 3)).reshape(n_out, 45),
        transl=lin(record.transl), betas=record.betas, hand_template=record.hand_template,
        object_name=record.object_name, object_mesh=record.object_mesh,
        object_rotation=rot(record.object_rotation), object_translation=lin(record.object_translation),
        contact=None if record.contact is None else record.contact[nearest],
        joints=None if record.joints is None else lin(record.joints),
        subject=record.subject, synthetic=record.synthetic)


def mirror_record(record: SequenceRecord) -> SequenceRecord:
    """A left-hand record as the equivalent right-hand one (the world mirrored by x -> -x).
    The object's own frame is mirrored too: use its mirrored mesh with the returned pose."""
    if record.side != "left":
        return record
    t = record.num_frames
    return SequenceRecord(
        name=record.name, source=record.source, side="right", fps=record.fps,
        global_orient=mirror_axis_angle(record.global_orient),
        hand_pose=mirror_axis_angle(record.hand_pose.reshape(t, 15, 3)).reshape(t, 45),
        transl=record.transl * MIRROR, betas=record.betas,
        hand_template=None if record.hand_template is None else record.hand_template * MIRROR,
        object_name=record.object_name, object_mesh=record.object_mesh,
        object_rotation=mirror_matrix(record.object_rotation), object_translation=record.object_translation * MIRROR,
        contact=record.contact, joints=None if record.joints is None else record.joints * MIRROR,
        subject=record.subject, synthetic=record.synthetic)


def hand_joints(model_data: HandModelData, record: SequenceRecord) -> np.ndarray:
    """(T,21,3) joints of a right-hand record (after :func:`mirror_record`), from the model
    with the subject's template (or its betas), float64; only the joints are posed
    (:func:`pipeline.hand.joints.posed_joints`), not the mesh."""
    if record.side != "right":
        raise ValueError("hand_joints expects a right-hand record (mirror left hands first)")
    template = record.hand_template if record.hand_template is not None else model_data.v_template
    model = JointModel.from_hand(model_with_template(model_data, template, side="right", dtype=torch.float64))
    t = record.num_frames
    betas = torch.zeros(1, 10, dtype=torch.float64)
    if record.betas is not None and record.hand_template is None:
        betas = torch.as_tensor(record.betas, dtype=torch.float64)[None]
    full_pose = torch.as_tensor(np.concatenate([record.global_orient, record.hand_pose], 1))
    with torch.no_grad():
        return posed_joints(model, betas, full_pose, torch.as_tensor(record.transl)).numpy().reshape(t, 21, 3)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def interaction_segments(near: np.ndarray, other_touch: np.ndarray, own_touch: np.ndarray | None,
                         min_frames: int, require_contact: bool) -> list[tuple[int, int]]:
    """[start, stop) runs where ``near & ~other_touch`` holds for >= min_frames frames; with
    ``require_contact`` and contacts known (own_touch not None) a run must contain a touch."""
    out = []
    for a, b in _runs(near & ~other_touch):
        if b - a < min_frames:
            continue
        if require_contact and own_touch is not None and not own_touch[a:b].any():
            continue
        out.append((a, b))
    return out


def sequence_seed(seed: int, name: str) -> np.random.Generator:
    """A generator seeded by (seed, name): the same for any worker count or order."""
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


@dataclass
class Segment:
    """One canonicalized interaction segment (right hand; T frames at the target fps).

    joints_local (T,21,3) = R_w^T (j - w); wrist_pos (T,3); wrist_rot (T,3,3);
    object_rot (T,3,3); object_transl (T,3) (the object as mirrored when ``mirrored``);
    global_orient (T,3), hand_pose (T,45), transl (T,3): right-hand MANO params
    (flat_hand_mean); traj (T,252); hand_template (V,3) right-hand template; start: the
    first frame's index in the resampled record; origin: "mocap" or "obman" (sequences
    synthesized from static grasps, which training may leave out)."""

    name: str
    record_name: str
    side: str
    mirrored: bool
    object_name: str
    split: str
    subject: str
    source: str
    synthetic: bool
    start: int
    joints_local: np.ndarray
    wrist_pos: np.ndarray
    wrist_rot: np.ndarray
    object_rot: np.ndarray
    object_transl: np.ndarray
    global_orient: np.ndarray
    hand_pose: np.ndarray
    transl: np.ndarray
    traj: np.ndarray
    hand_template: np.ndarray
    origin: str = "mocap"

    @property
    def num_frames(self) -> int:
        return len(self.wrist_pos)


def canonical_segments(record: SequenceRecord, model_data: HandModelData, surface: ObjectField,
                       params: FrameParams) -> list[Segment]:
    """The interaction segments of one record (any side, any frame rate).

    surface: the object's mesh in its own (unmirrored) frame, for closest points.
    """
    side = record.side
    if params.require_contact and record.contact is not None:
        own_ids = RIGHT_HAND_IDS if side == "right" else LEFT_HAND_IDS
        if not np.isin(record.contact, own_ids).any():
            return []            # this hand never touches the object: no segment can qualify
    rec = mirror_record(resample_record(record, params.fps))
    joints = hand_joints(model_data, rec)                                       # (T,21,3)
    if not np.isfinite(joints).all():
        raise DataFormatError(f"{record.name}: hand joints are not finite")
    wrist_pos = joints[:, 0]
    wrist_rot = axis_angle_to_matrix(rec.global_orient)
    nearest_world, dist = nearest_object_points(surface, wrist_pos, rec.object_rotation, rec.object_translation,
                                                mirrored=side == "left")
    near = dist <= params.max_wrist_distance
    t = rec.num_frames
    own_touch = other_touch = None
    if rec.contact is not None:
        own_ids = RIGHT_HAND_IDS if side == "right" else LEFT_HAND_IDS
        other_ids = LEFT_HAND_IDS if side == "right" else RIGHT_HAND_IDS
        own_touch = np.isin(rec.contact, own_ids).any(1)
        other_touch = np.isin(rec.contact, other_ids).any(1)
    segments = interaction_segments(near, np.zeros(t, bool) if other_touch is None else other_touch,
                                    own_touch, params.min_frames, params.require_contact)
    template = rec.hand_template
    if template is None:
        betas = torch.as_tensor(rec.betas if rec.betas is not None else np.zeros(10))[None]
        template = (torch.as_tensor(model_data.v_template)[None]
                    + blend_shapes(betas, torch.as_tensor(model_data.shapedirs[..., :betas.shape[1]])))[0].numpy()
    out = []
    for k, (a, b) in enumerate(segments):
        sl = slice(a, b)
        local = np.einsum("tji,tkj->tki", wrist_rot[sl], joints[sl] - wrist_pos[sl, None])
        out.append(Segment(
            name=f"{record.name}/{side}/{k}", record_name=record.name, side=side, mirrored=side == "left",
            object_name=record.object_name, split=object_split(record.object_name), subject=record.subject,
            source=record.source, synthetic=record.synthetic, start=a, joints_local=local,
            wrist_pos=wrist_pos[sl], wrist_rot=wrist_rot[sl], object_rot=rec.object_rotation[sl],
            object_transl=rec.object_translation[sl], global_orient=rec.global_orient[sl],
            hand_pose=rec.hand_pose[sl], transl=rec.transl[sl],
            traj=trajectory_features(wrist_pos[sl], wrist_rot[sl], nearest_world[sl]),
            hand_template=np.asarray(template)))
    return out
