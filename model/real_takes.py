"""Real captures to GRAB-format data: the MyoDM takes (real GRAB motion retargeted to the MyoHand)
with the project's hand fitted and contact-repaired per take.

Per take (:func:`convert_take`):

1. the 21 MANO-order joints by the MyoHand's forward kinematics
   (:func:`pipeline.data.myodm.kinematics.myohand_joints`, done once in the stage's process)
   and the object's pose (:func:`pipeline.data.myodm.kinematics.object_pose`), re-expressed
   for the object library's centred mesh (the STL's bounding-box centre ``c`` moved to the
   origin: ``t' = t + R c``);
2. resampled from the take's 50 Hz to ``fps`` (linear for joints and positions, SLERP for
   rotations);
3. the hand fitted to the joints (:func:`model.fit_mano.fit_mano`: one shape per take, the
   smoothness and acceleration terms), then repaired against the object
   (:func:`model.contact_repair.repair_contact`);
4. measured before and after the repair, with exact distances: joint residual to the captured
   joints (mm), penetration depth (PD, mm: per frame the deepest hand vertex inside the
   object, averaged over frames), the deepest vertex of the take (mm), and how many of the
   capture's finger contacts end within ``kept_mm`` of the surface;
5. written in GRAB's layout (:func:`pipeline.data.myodm.grab_format.write_take`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from model.contact_repair import RepairParams, finger_pads, repair_contact
from model.fit_mano import FitWeights, ObjectTrack, fit_mano
from pipeline.data.myodm.grab_format import contact_ids, write_take
from pipeline.data.myodm.kinematics import object_pose
from pipeline.data.myodm.takes import MyoTake
from pipeline.data.records import DataFormatError
from pipeline.data.splits import object_split
from pipeline.data.mesh_file import read_mesh
from pipeline.evaluation.metrics import ObjectGeometry, penetration_depth_mm
from pipeline.geometry.object_frame import to_object_frame
from pipeline.geometry.resample import lerp_frames, resample_weights, slerp_matrices
from pipeline.hand.layer import HandModel
from pipeline.hand.lbs import blend_shapes

SOURCES = ("myosuite", "folder")


@dataclass(frozen=True)
class RealMocapParams:
    """params.yaml ``real_mocap`` (each key commented there): where the takes are (``source``,
    ``root``), the output rate, the fit's weights and iterations, the repair's settings, the
    contact map's threshold, and the workers."""

    source: str = "myosuite"
    root: str | None = None
    takes: tuple[str, ...] | None = None
    skip_bad: bool = False
    fps: float = 30.0
    fit_iterations: int = 5
    betas: float = 1000.0
    pose: float = 0.01
    smooth: float = 0.1
    accel: float = 0.01
    contact_mm: float = 5.0
    penetration: float = 30.0
    contact: float = 30.0
    repair_steps: int = 4
    kept_mm: float = 2.0
    contact_threshold: float = 0.003
    workers: int = 2
    threads: int = 1

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"real_mocap.source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if self.source == "folder" and not self.root:
            raise ValueError("real_mocap.root must name the takes' folder when real_mocap.source is folder")
        if not self.fps > 0:
            raise ValueError(f"real_mocap.fps must be positive, got {self.fps}")

    @property
    def weights(self) -> FitWeights:
        return FitWeights(betas=self.betas, pose=self.pose, smooth=self.smooth, accel=self.accel)

    @property
    def repair(self) -> RepairParams:
        return RepairParams(contact_mm=self.contact_mm, penetration=self.penetration, contact=self.contact,
                            steps=self.repair_steps)


@dataclass(frozen=True)
class TakeInput:
    """What converting one take needs besides the hand: the take, its 21 joints (T,21,3) m at
    the take's rate, the object body's offset (3,) m, the library's centred mesh file and
    the offset of its centre in the take's (STL's) frame, ``centre`` (3,) m."""

    take: MyoTake
    joints: np.ndarray
    body_offset: np.ndarray
    mesh_file: Path
    centre: np.ndarray


def resample_take(joints: np.ndarray, rotations: np.ndarray, translations: np.ndarray, fps_in: float,
                  fps_out: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """joints (T,21,3), object rotations (T,3,3) and translations (T,3) from ``fps_in`` to
    ``fps_out`` (frames at k / fps_out within the take): linear, SLERP, linear."""
    lo, hi, s, _ = resample_weights(len(joints), fps_in, fps_out)
    return lerp_frames(joints, lo, hi, s), slerp_matrices(rotations, lo, hi, s), lerp_frames(translations, lo, hi, s)


def _penetration(geometry: ObjectGeometry, local: np.ndarray) -> tuple[float, float]:
    """PD (:func:`pipeline.evaluation.metrics.penetration_depth_mm`, mm) and the deepest vertex
    of the take (mm) of hand vertices (T,V,3) in the object's frame."""
    mean, per_frame = penetration_depth_mm(geometry, local)
    return mean, float(per_frame.max())


def _signed(geometry: ObjectGeometry, local: np.ndarray) -> np.ndarray:
    """Exact signed distances (T,P) m of points (T,P,3) in the object's frame."""
    return geometry.field.signed_distance(local.reshape(-1, 3)).reshape(local.shape[:2])


def shaped_template(hand: HandModel, betas: torch.Tensor) -> np.ndarray:
    """The hand's template with ``betas`` (S,) applied, (V,3) m: a GRAB ``vtemp``."""
    with torch.no_grad():
        return (hand.v_template + blend_shapes(betas[None], hand.shapedirs[..., : betas.shape[-1]])[0]).double().numpy()


def convert_take(hand: HandModel, job: TakeInput, out_root: Path, p: RealMocapParams) -> dict:
    """Fit, repair, measure and write one take (module docstring); returns its manifest row."""
    take = job.take
    rot, trans = object_pose(take.object_position, take.object_quaternion, job.body_offset)
    trans = trans + rot @ job.centre
    joints, rot, trans = resample_take(job.joints, rot, trans, take.fps, p.fps)
    dtype = hand.v_template.dtype
    target = torch.as_tensor(joints, dtype=dtype)
    mesh = read_mesh(job.mesh_file)
    geometry = ObjectGeometry.from_mesh(mesh)
    track = ObjectTrack(geometry.field.signed_distance, np.asarray(mesh.bounds, np.float64), rot, trans)
    fit = fit_mano(hand, target, p.weights, iterations=p.fit_iterations)
    repaired = repair_contact(hand, fit, target, track, p.weights, p.repair)
    rot_t, trans_t = torch.as_tensor(rot, dtype=dtype), torch.as_tensor(trans, dtype=dtype)
    local_before = to_object_frame(fit.vertices, rot_t, trans_t).double().numpy()
    local_after = to_object_frame(repaired.fit.vertices, rot_t, trans_t).double().numpy()
    pd_before, deep_before = _penetration(geometry, local_before)
    pd_after, deep_after = _penetration(geometry, local_after)
    kept = _kept_contacts(geometry, local_after, repaired.contacts, finger_pads(hand), p.kept_mm)
    per_joint = (repaired.fit.joints - target).norm(dim=-1).mean(0).double().numpy() * 1000.0
    parts = hand.weights.argmax(-1).numpy()
    contact = contact_ids(np.asarray(mesh.vertices), local_after, parts, p.contact_threshold)
    template = shaped_template(hand, repaired.fit.betas)
    write_take(out_root, take.name, take.object_name, take.action, p.fps, repaired.fit.global_orient.double().numpy(),
               repaired.fit.hand_pose.double().numpy(), repaired.fit.transl.double().numpy(), template,
               hand.faces.numpy(), hand.hands_components.double().numpy(), rot, trans, job.mesh_file, contact)
    betas = repaired.fit.betas.double().numpy()
    return {"take": take.name, "object": take.object_name, "action": take.action, "split": object_split(take.object_name),
            "file": str(take.path.name), "frames_in": take.num_frames, "fps_in": round(take.fps, 3),
            "frames": len(joints), "residual_fit_mm": round(fit.joint_error_mm, 3),
            "residual_repaired_mm": round(repaired.fit.joint_error_mm, 3),
            "residual_repaired_max_joint_mm": round(float(per_joint.max()), 3),
            "pd_fit_mm": round(pd_before, 3), "pd_repaired_mm": round(pd_after, 3),
            "deepest_fit_mm": round(deep_before, 3), "deepest_repaired_mm": round(deep_after, 3),
            "finger_contacts": int(repaired.contacts.sum()), "contacts_kept": int(kept),
            "contact_frames": int(repaired.contacts.any(1).sum()),
            **{f"beta{i}": round(float(b), 4) for i, b in enumerate(betas)}}


def _kept_contacts(geometry: ObjectGeometry, local: np.ndarray, contacts: np.ndarray, pads: list[np.ndarray],
                   kept_mm: float) -> int:
    """How many (frame, finger) contacts of ``contacts`` (T,5) have their pad's nearest vertex
    within ``kept_mm`` of the surface (exact distances) in ``local`` (T,V,3)."""
    kept = 0
    for k, pad in enumerate(pads):
        frames = np.nonzero(contacts[:, k])[0]
        if len(frames):
            d = _signed(geometry, local[frames][:, pad]).min(1) * 1000.0
            kept += int((np.abs(d) <= kept_mm).sum())
    return kept


def mesh_centre(stl_bounds: np.ndarray, library_bounds: np.ndarray, extent_tol: float, source: str) -> np.ndarray:
    """The library mesh's origin in the take's object frame: the STL's bounding-box centre
    minus the library mesh's (0 up to rounding), (3,) m; refuses a library mesh of another
    size than the take's object (``source`` names it)."""
    stl_bounds, library_bounds = np.asarray(stl_bounds, np.float64), np.asarray(library_bounds, np.float64)
    ext_a, ext_b = np.ptp(stl_bounds, 0), np.ptp(library_bounds, 0)
    if np.abs(ext_a - ext_b).max() > extent_tol:
        raise DataFormatError(f"{source}: the library's mesh has extents {np.round(ext_b, 4)} m, the take's object "
                              f"{np.round(ext_a, 4)} m: not the same object")
    return stl_bounds.mean(0) - library_bounds.mean(0)
