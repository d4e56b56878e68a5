"""Canonicalized frames: from any reader's SequenceRecord to the model's per-frame inputs.

Steps (the published preprocessing, DESIGN "Facts from the published GEARS code"):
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
   trajectory feature (:func:`trajectory_features`).
"""

from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass

import numpy as np
import open3d as o3d
import torch
import trimesh

from pipeline.data.grab import LEFT_HAND_IDS, RIGHT_HAND_IDS
from pipeline.data.records import DataFormatError, SequenceRecord
from pipeline.data.splits import object_split
from pipeline.geometry.rotations import (axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_quaternion,
                                         matrix_to_rotation_6d, mirror_axis_angle, mirror_matrix,
                                         quaternion_slerp, quaternion_to_matrix)
from pipeline.geometry.sensors import MIRROR, to_object_frame
from pipeline.hand.joints import JointModel, posed_joints
from pipeline.hand.layer import model_with_template
from pipeline.hand.lbs import blend_shapes
from pipeline.hand.model_file import HandModelData

TRAJ_OFFSETS = np.arange(-30, 31, 3)   # frames at 30 fps: 10 past, current, 10 future (±1 s at 10 Hz)
TRAJ_DIM = len(TRAJ_OFFSETS) * 12       # 252


@dataclass(frozen=True)
class FrameParams:
    fps: float = 30.0
    max_wrist_distance: float = 0.5
    min_frames: int = 30
    require_contact: bool = True
    sides: tuple[str, ...] = ("right", "left")


def resample_weights(n_in: int, fps_in: float, fps_out: float, n_out: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where output frames at times k/fps_out fall among n_in input frames at fps_in.

    n_out: output frames (default: those within the input's duration; later ones are held at
    the last input frame). Returns lo, hi (n_out,) int input frames, s (n_out,) in [0, 1]
    (output = x[lo] + s (x[hi] - x[lo])) and nearest (n_out,) int, the nearest input frame.
    """
    if n_out is None:
        n_out = int(np.floor((n_in - 1) * fps_out / fps_in + 1e-9)) + 1
    pos = np.arange(n_out) * fps_in / fps_out
    lo = np.minimum(np.floor(pos + 1e-9).astype(int), n_in - 1)
    hi = np.minimum(lo + 1, n_in - 1)
    s = np.clip(pos - lo, 0.0, 1.0)
    s[np.abs(s) < 1e-9] = 0.0
    return lo, hi, s, np.minimum(np.rint(pos).astype(int), n_in - 1)


def lerp_frames(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """x (T,...) linearly interpolated at (lo, hi, s) of :func:`resample_weights`."""
    return x[lo] + (x[hi] - x[lo]) * s.reshape((-1,) + (1,) * (x.ndim - 1))


def slerp_matrices(mats: np.ndarray, lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotations (T,...,3,3) interpolated by SLERP at (lo, hi, s) -> (len(lo),...,3,3) float64."""
    q = matrix_to_quaternion(torch.as_tensor(mats, dtype=torch.float64))
    w = torch.as_tensor(s, dtype=torch.float64).reshape((-1,) + (1,) * (q.dim() - 2))
    return quaternion_to_matrix(quaternion_slerp(q[lo], q[hi], w)).numpy()


def slerp_axis_angle(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Axis-angle rotations (T,...,3) interpolated by SLERP -> (len(lo),...,3) float64."""
    return matrix_to_axis_angle(slerp_matrices(axis_angle_to_matrix(x.astype(np.float64)), lo, hi, s))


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


def trajectory_features(wrist_pos: np.ndarray, wrist_rot: np.ndarray, nearest_point: np.ndarray) -> np.ndarray:
    """The 252-value trajectory feature of each frame of one segment.

    wrist_pos (T,3), wrist_rot (T,3,3) world; nearest_point (T,3): the object surface point
    nearest each frame's wrist, world. For frame i and each j = clamp(i + o, 0, T-1),
    o in -30..30 step 3: [R_i^T (n_j - w_j), R_i^T (w_j - w_i), 6-D of R_i^T R_j (first two
    rows)], concatenated over the 21 j in order -> (T,252) float32. Metres.
    """
    t = len(wrist_pos)
    j = np.clip(np.arange(t)[:, None] + TRAJ_OFFSETS[None, :], 0, t - 1)        # (T,21)
    rt = np.swapaxes(wrist_rot, -1, -2)[:, None]                                # (T,1,3,3)
    disp = (rt @ (nearest_point[j] - wrist_pos[j])[..., None])[..., 0]
    rel = (rt @ (wrist_pos[j] - wrist_pos[:, None])[..., None])[..., 0]
    rot6 = matrix_to_rotation_6d(rt @ wrist_rot[j])
    return np.concatenate([disp, rel, rot6], -1).reshape(t, TRAJ_DIM).astype(np.float32)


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


class SurfaceQuery:
    """Exact closest points on a mesh (open3d RaycastingScene), in the mesh's frame;
    ``mirrored=True`` answers for the mesh mirrored by x -> -x."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        if len(mesh.faces) == 0:
            raise DataFormatError("object mesh has no faces")
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                                  o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))

    def closest(self, points: np.ndarray, mirrored: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """points (Q,3) -> closest surface points (Q,3) float64 and distances (Q,)."""
        q = points * MIRROR if mirrored else points
        res = self._scene.compute_closest_points(o3d.core.Tensor(np.asarray(q, np.float32)))
        c = res["points"].numpy().astype(np.float64)
        c = c * MIRROR if mirrored else c
        return c, np.linalg.norm(c - points, axis=1)


def nearest_object_points(surface: SurfaceQuery, wrist_pos: np.ndarray, object_rot: np.ndarray,
                          object_transl: np.ndarray, mirrored: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The object surface point nearest each frame's wrist, world (T,3), and its distance (T,) m.

    wrist_pos (T,3) world; object_rot (T,3,3), object_transl (T,3): object pose (of the mesh
    mirrored by x -> -x when ``mirrored``)."""
    nearest_obj, dist = surface.closest(to_object_frame(wrist_pos, object_rot, object_transl), mirrored=mirrored)
    return np.einsum("tij,tj->ti", object_rot, nearest_obj) + object_transl, dist


def canonical_segments(record: SequenceRecord, model_data: HandModelData, surface: SurfaceQuery,
                       params: FrameParams) -> list[Segment]:
    """The interaction segments of one record (any side, any frame rate).

    surface: closest-point queries on the object's mesh in its own (unmirrored) frame.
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
