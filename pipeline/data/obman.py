"""ObMan meta files: writing synthetic ones, reading real or synthetic ones.

Layout: ``obman/{split}/meta/{idx:08d}.pkl``, one static grasp per file. Every 3-D value is
in ObMan's Blender camera frame (x right, y up, -z forward, metres); the reader converts it
to the OpenCV camera frame (x right, y down, z forward) with ``diag(1, -1, -1)``.

Keys, as written by :func:`write_obman_meta` (``*`` = read by :func:`read_obman_meta`):

- ``side``\\* 'right' | 'left'.
- ``coords_3d``\\* (21,3) joints in ObMan's order (wrist; thumb, index, middle, ring, pinky,
  each base to tip; see :data:`OBMAN_FROM_OURS`).
- ``verts_3d``\\* (V,3) hand vertices.
- ``hand_pose``\\* (48,) = 3 global + 45 articulation (axis-angle, ``flat_hand_mean=True``).
  The global part written here is the hand's global orientation **in the Blender camera
  frame**; real ObMan's is in GraspIt's frame (and real files often hold only the 45-D
  part), so the reader never trusts it: it recovers the global pose from the joints.
- ``pca_pose``\\* (45,) coefficients with ``pca_pose @ hands_components == hand_pose[3:]``
  when the writer is given the model's components, else zeros.
- ``hand_trans`` (3,) MANO ``transl`` that, with ``hand_pose`` and ``shape``, poses the hand
  in the Blender camera frame (our layer's convention; not read back).
- ``hand_global_rot`` (3,3) the rotation matrix of ``hand_pose[:3]``.
- ``shape``\\* (10,) betas.
- ``affine_transform``\\* (4,4) object-model frame -> Blender camera, object scale included:
  ``A[:3,:3] = s R``.
- ``obj_path``\\* the object's mesh (synthetic files: relative to the dataset root, the folder
  holding ``{split}/``); ``class_id``\\*, ``sample_id``\\* (synthetic: both the object name).
- ``obj_scale`` s; ``grasp_quality``, ``grasp_epsilon``, ``grasp_volume``: 0.0 in synthetic
  files (GraspIt's quality measures are not computed for our grasps).
- render fields: ``cam_extr`` (4,4) world (the grasp's object frame, metres) -> Blender
  camera; ``cam_calib`` (3,3) pinhole intrinsics (480 px focal, 256 x 256 image) acting on
  OpenCV-frame points; ``coords_2d`` (21,2) the joints' pixel coordinates. (ObMan's own
  loaders use the name ``cam_extr`` for the fixed Blender -> OpenCV flip; our reader reads
  none of these.)
- ``synthetic`` True (only in our files).
"""

from __future__ import annotations

import logging
import os
import pickle
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import torch

from pipeline.atomic import atomic_write_bytes
from pipeline.data.records import DataFormatError, SequenceRecord, StaticGrasp
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from pipeline.hand.layer import HandModel, load_hand_model
from pipeline.hand.rigid import apply_rigid
from pipeline.safe_pickle import UnsafePickleError, load_pickle

# ObMan joint k is our joint OBMAN_FROM_OURS[k]. Ours: 0 wrist; 1-3 index; 4-6 middle;
# 7-9 pinky; 10-12 ring; 13-15 thumb; 16-20 tips thumb, index, middle, ring, pinky.
OBMAN_FROM_OURS = (0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20)
# our joint k is ObMan joint OURS_FROM_OBMAN[k]
OURS_FROM_OBMAN = tuple(int(i) for i in np.argsort(OBMAN_FROM_OURS))

FOCAL_PX = 480.0
IMAGE_SIZE = 256
OBMAN_FPS = 30.0  # nominal: a meta file is one static frame

REQUIRED_KEYS = ("side", "coords_3d", "verts_3d", "hand_pose", "pca_pose", "shape",
                 "affine_transform", "obj_path", "class_id", "sample_id")
ARTICULATIONS = ("hand_pose", "pca_pose")

_log = logging.getLogger(__name__)


def blender_to_opencv() -> np.ndarray:
    """(3,3) ``diag(1, -1, -1)``: Blender camera coordinates -> OpenCV camera coordinates
    (its own inverse; a proper rotation, so hand and object poses stay rotations)."""
    return np.diag([1.0, -1.0, -1.0])


def ours_to_obman_joints(joints: np.ndarray) -> np.ndarray:
    """(...,21,3) in our joint order -> (...,21,3) in ObMan's ``coords_3d`` order."""
    return np.asarray(joints)[..., list(OBMAN_FROM_OURS), :]


def obman_to_ours_joints(joints: np.ndarray) -> np.ndarray:
    """(...,21,3) in ObMan's ``coords_3d`` order -> (...,21,3) in our joint order."""
    return np.asarray(joints)[..., list(OURS_FROM_OBMAN), :]


def camera_intrinsics(focal_px: float = FOCAL_PX, image_size: int = IMAGE_SIZE) -> np.ndarray:
    """(3,3) pinhole intrinsics for OpenCV-frame points, principal point at the image centre."""
    c = image_size / 2.0
    return np.array([[focal_px, 0.0, c], [0.0, focal_px, c], [0.0, 0.0, 1.0]])


def look_at_camera(rng: np.random.Generator, target: np.ndarray | None = None,
                   distance_range: tuple[float, float] = (0.4, 0.6),
                   max_roll_deg: float = 10.0) -> np.ndarray:
    """A random Blender camera looking at ``target`` (3,) (default the origin).

    The camera sits at a uniformly random direction, ``distance_range`` metres from the
    target, its -z axis through the target, y roughly along world +z, then rolled about its
    optical axis by a uniform angle in +-``max_roll_deg``. Returns (4,4) world -> Blender
    camera (so the target lands on the camera's -z axis).
    """
    target = np.zeros(3) if target is None else np.asarray(target, dtype=np.float64)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    distance = rng.uniform(*distance_range)
    centre = target + distance * direction
    forward = -direction                                   # camera -z, in world coordinates
    up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ up) > 0.95:                            # looking straight up or down
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    cam_to_world = np.stack([right, cam_up, -forward], axis=1)   # columns: camera x, y, z
    roll = np.deg2rad(rng.uniform(-max_roll_deg, max_roll_deg))
    c, s = np.cos(roll), np.sin(roll)
    roll_z = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rotation = roll_z @ cam_to_world.T
    extr = np.eye(4)
    extr[:3, :3] = rotation
    extr[:3, 3] = -rotation @ centre
    return extr


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid motion: rotation R (3,3) (det +1) and t (3,) minimising
    ``sum |R source_i + t - target_i|^2``. source, target (N,3), N >= 3 not collinear."""
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    cs, ct = source.mean(0), target.mean(0)
    h = (source - cs).T @ (target - ct)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rotation, ct - rotation @ cs


def _check_layer(model: HandModel) -> None:
    if model.num_pca_comps is not None or not model.flat_hand_mean:
        raise ValueError("the hand model must take a 45-D axis-angle pose with flat_hand_mean=True "
                         "(load_hand_model(path, side) with the default options)")


def _pose(model: HandModel, global_orient: np.ndarray, hand_pose45: np.ndarray,
          betas: np.ndarray, transl: np.ndarray):
    """Pose one hand: inputs (3,), (45,), (S,), (3,) -> numpy (vertices (V,3), joints (21,3))."""
    dtype = model.v_template.dtype

    def t(x):
        return torch.as_tensor(np.asarray(x, dtype=np.float64)[None], dtype=dtype)

    with torch.no_grad():
        out = model(t(global_orient), t(hand_pose45), t(betas), t(transl))
    return out.vertices[0].double().numpy(), out.joints[0].double().numpy()


def fit_global_pose(model: HandModel, hand_pose45: np.ndarray, betas: np.ndarray,
                    joints21: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form global pose of a hand whose articulation and shape are known.

    model: the layer for the hand's side (45-D pose, flat_hand_mean=True); hand_pose45
    (45,) axis-angle; betas (S,); joints21 (21,3) metres, in our joint order. Poses the
    hand with zero global orientation and translation (joints x, wrist x_0 = the shaped
    template's wrist j0), fits ``joints21 ~ R x + t`` (Kabsch), and since MANO rotates about
    j0 (``v = R (x - j0) + j0 + transl``) returns global_orient = axis-angle of R (3,) and
    transl = ``t + R j0 - j0`` (3,).
    """
    _check_layer(model)
    _, x = _pose(model, np.zeros(3), hand_pose45, betas, np.zeros(3))
    rotation, t = kabsch(x, joints21)
    j0 = x[0]
    return matrix_to_axis_angle(rotation), t + rotation @ j0 - j0


def _as_grasp_array(grasp: StaticGrasp, key: str, shape: tuple) -> np.ndarray:
    value = np.asarray(getattr(grasp, key), dtype=np.float64)
    if len(shape) != value.ndim or any(s not in (-1, v) for s, v in zip(shape, value.shape)):
        raise ValueError(f"grasp {grasp.object_name!r}: {key} has shape {value.shape}, expected {shape}")
    if not np.isfinite(value).all():
        raise ValueError(f"grasp {grasp.object_name!r}: {key} contains NaN or infinite values")
    return value


def _dataset_root(meta_path: Path) -> Path:
    """``root/{split}/meta/x.pkl`` -> ``root``."""
    return meta_path.parent.parent.parent


def write_obman_meta(path: str | Path, grasp: StaticGrasp, object_scale: float,
                     rng: np.random.Generator, split_name: str, *,
                     hand_components: np.ndarray | None = None) -> Path:
    """Write one synthetic ObMan meta pickle (protocol 2, atomically) from a static grasp.

    path: ``.../{split_name}/meta/{idx:08d}.pkl``. grasp: the hand in the object's frame
    (metres) around the object mesh ``grasp.object_mesh`` scaled by ``object_scale`` (its
    model-frame vertices v sit at ``object_scale * v``; pass 1.0 for a mesh already in
    metres). rng draws the camera (:func:`look_at_camera`). hand_components: the (45,45)
    PCA rows of the grasp side's model (``HandModel.hands_components``; a left model's are
    the mirrored right ones), for ``pca_pose`` (zeros when None). The keys are listed in the module
    docstring. Returns ``path``.
    """
    path = Path(path)
    if path.parent.name != "meta" or path.parent.parent.name != split_name:
        raise ValueError(f"{path}: an ObMan meta file must live at <root>/{split_name}/meta/<idx>.pkl")
    if grasp.side not in ("right", "left"):
        raise ValueError(f"grasp {grasp.object_name!r}: side must be 'right' or 'left', got {grasp.side!r}")
    scale = float(object_scale)
    if not np.isfinite(scale) or scale <= 0:
        raise ValueError(f"object_scale must be a positive number, got {object_scale!r}")
    joints = _as_grasp_array(grasp, "joints", (21, 3))
    vertices = _as_grasp_array(grasp, "vertices", (-1, 3))
    global_orient = _as_grasp_array(grasp, "global_orient", (3,))
    hand_pose = _as_grasp_array(grasp, "hand_pose", (45,))
    betas = _as_grasp_array(grasp, "betas", (10,))
    transl = _as_grasp_array(grasp, "transl", (3,))

    extr = look_at_camera(rng)
    rot, trans = extr[:3, :3], extr[:3, 3]
    joints_cam = joints @ rot.T + trans
    verts_cam = vertices @ rot.T + trans
    j0 = joints[0] - transl                      # the shaped template's wrist (posed wrist - transl)
    orient_cam, transl_cam = apply_rigid(global_orient, transl, j0, rot, trans)
    hand_rot_cam = axis_angle_to_matrix(orient_cam)
    affine = extr @ np.diag([scale, scale, scale, 1.0])

    if hand_components is None:
        pca_pose = np.zeros(45)
    else:
        comps = np.asarray(hand_components, dtype=np.float64)
        if comps.shape != (45, 45):
            raise ValueError(f"hand_components must have shape (45, 45), got {comps.shape}")
        pca_pose = np.linalg.lstsq(comps.T, hand_pose, rcond=None)[0]

    calib = camera_intrinsics()
    pix = (joints_cam @ blender_to_opencv().T) @ calib.T
    coords_2d = pix[:, :2] / pix[:, 2:3]

    mesh = Path(grasp.object_mesh).resolve()       # a relative path is taken from the cwd
    try:  # relative to the dataset root, so the dataset can move with its objects
        obj_path = os.path.relpath(mesh, _dataset_root(path).resolve())
    except ValueError:  # on another drive (Windows): keep it absolute
        obj_path = str(mesh)
    meta = {
        "side": grasp.side,
        "coords_3d": ours_to_obman_joints(joints_cam),
        "verts_3d": verts_cam,
        "hand_pose": np.concatenate([matrix_to_axis_angle(hand_rot_cam), hand_pose]),
        "pca_pose": pca_pose,
        "hand_trans": transl_cam,
        "hand_global_rot": hand_rot_cam,
        "shape": betas,
        "affine_transform": affine,
        "obj_path": obj_path,
        "class_id": grasp.object_name,
        "sample_id": grasp.object_name,
        "obj_scale": scale,
        "grasp_quality": 0.0,
        "grasp_epsilon": 0.0,
        "grasp_volume": 0.0,
        "cam_extr": extr,
        "cam_calib": calib,
        "coords_2d": coords_2d,
        "synthetic": True,
    }
    atomic_write_bytes(path, pickle.dumps(meta, protocol=2))
    return path


def _array(meta: dict, key: str, shapes: tuple[tuple[int, ...], ...], source: Path) -> np.ndarray:
    """meta[key] as float64 with one of ``shapes`` and finite values, else DataFormatError."""
    try:
        value = np.asarray(meta[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataFormatError(f"{source}: {key} is not a numeric array "
                              f"(got {type(meta[key]).__name__})") from None
    if value.shape not in shapes:
        expected = " or ".join(str(s) for s in shapes)
        raise DataFormatError(f"{source}: {key} has shape {value.shape}, expected {expected}")
    if not np.isfinite(value).all():
        raise DataFormatError(f"{source}: {key} contains NaN or infinite values")
    return value


def _text(meta: dict, key: str, source: Path) -> str:
    value = meta[key]
    if isinstance(value, bytes):
        value = value.decode("latin1")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if not isinstance(value, str):
        raise DataFormatError(f"{source}: {key} must be a string, got {type(value).__name__}")
    return value


def split_affine(affine: np.ndarray, source: Path | str = "<affine>", tol: float = 1e-4
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """(4,4) ``[[s R, t], [0, 1]]`` -> (R (3,3), t (3,), s). DataFormatError when the block
    is not a positive multiple of a rotation (relative tolerance ``tol``) or the last row
    is not (0, 0, 0, 1)."""
    if np.abs(affine[3] - [0.0, 0.0, 0.0, 1.0]).max() > tol:
        raise DataFormatError(f"{source}: affine_transform's last row is {affine[3].tolist()}, "
                              "expected [0, 0, 0, 1]")
    block = affine[:3, :3]
    det = np.linalg.det(block)
    if det <= 0:
        raise DataFormatError(f"{source}: affine_transform has determinant {det:.3g} (not a scaled rotation)")
    scale = float(np.cbrt(det))
    rotation = block / scale
    if np.abs(rotation.T @ rotation - np.eye(3)).max() > tol:
        raise DataFormatError(f"{source}: affine_transform's 3x3 block is not a uniformly scaled rotation")
    return rotation, affine[:3, 3].copy(), scale


def _object_mesh(meta: dict, source: Path, shapenet_root: str | Path | None) -> Path:
    class_id, sample_id = _text(meta, "class_id", source), _text(meta, "sample_id", source)
    obj_path = _text(meta, "obj_path", source)
    if shapenet_root is not None:
        mesh = Path(shapenet_root) / class_id / sample_id / "models" / "model_normalized.obj"
    else:
        mesh = Path(obj_path)
        if not mesh.is_absolute():
            mesh = _dataset_root(source) / mesh
    if not mesh.is_file():
        hint = "" if shapenet_root is not None else "; for real ObMan pass shapenet_root=<ShapeNetCore.v2 folder>"
        raise DataFormatError(f"{source}: object mesh {mesh} not found (obj_path={obj_path!r}){hint}")
    return mesh


def _load_meta(path: Path) -> dict:
    if not path.is_file():
        raise DataFormatError(f"{path}: ObMan meta file not found")
    try:
        meta = load_pickle(path)
    except UnsafePickleError:
        raise
    except ValueError as exc:  # corrupt stream; the message names the file
        raise DataFormatError(str(exc)) from None
    if not isinstance(meta, dict):
        raise DataFormatError(f"{path}: expected a dict, got {type(meta).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise DataFormatError(f"{path}: missing key(s) {', '.join(missing)}")
    return meta


def _read(path: Path, shapenet_root: str | Path | None, model_for_side: Callable[[str], HandModel],
          articulation: str, max_fit_error: float | None) -> tuple[SequenceRecord, float]:
    if articulation not in ARTICULATIONS:
        raise ValueError(f"articulation must be one of {ARTICULATIONS}, got {articulation!r}")
    meta = _load_meta(path)
    side = _text(meta, "side", path)
    if side not in ("right", "left"):
        raise DataFormatError(f"{path}: side must be 'right' or 'left', got {side!r}")
    coords = _array(meta, "coords_3d", ((21, 3),), path)
    hand_pose = _array(meta, "hand_pose", ((48,), (45,)), path)
    pca_pose = _array(meta, "pca_pose", ((45,),), path)
    betas = _array(meta, "shape", ((10,),), path)
    affine = _array(meta, "affine_transform", ((4, 4),), path)
    rot_blender, trans_blender, scale = split_affine(affine, path)
    mesh = _object_mesh(meta, path, shapenet_root)

    model = model_for_side(side)
    if model.side != side:
        raise ValueError(f"{path}: the hand is {side} but the hand model given is {model.side}")
    _check_layer(model)
    n_verts = model.v_template.shape[0]
    try:
        verts_shape = np.shape(meta["verts_3d"])
    except ValueError:  # ragged: reported by _array below
        verts_shape = ()
    if len(verts_shape) == 2 and verts_shape[1] == 3 and verts_shape[0] != n_verts:
        raise DataFormatError(f"{path}: verts_3d has {verts_shape[0]} vertices but the hand model has "
                              f"{n_verts}: read it with the hand model the file was made with")
    verts = _array(meta, "verts_3d", ((n_verts, 3),), path)

    flip = blender_to_opencv()
    joints = obman_to_ours_joints(coords) @ flip.T
    if articulation == "hand_pose":
        pose45 = hand_pose[-45:]
    else:
        pose45 = pca_pose @ model.hands_components.double().numpy()
    global_orient, transl = fit_global_pose(model, pose45, betas, joints)
    if max_fit_error is not None:
        fit_verts, fit_joints = _pose(model, global_orient, pose45, betas, transl)
        joint_err = np.linalg.norm(fit_joints - joints, axis=1).max()
        vert_err = np.linalg.norm(fit_verts - verts @ flip.T, axis=1).max()
        if max(joint_err, vert_err) > max_fit_error:
            other = ARTICULATIONS[1 - ARTICULATIONS.index(articulation)]
            raise DataFormatError(
                f"{path}: the hand model posed with {articulation!r} misses the stored hand by "
                f"{1000 * joint_err:.1f} mm (joints) / {1000 * vert_err:.1f} mm (vertices), over "
                f"{1000 * max_fit_error:.1f} mm: wrong hand model or pose convention "
                f"(try articulation={other!r})")

    class_id, sample_id = _text(meta, "class_id", path), _text(meta, "sample_id", path)
    split = path.parent.parent.name
    record = SequenceRecord(
        name=f"obman_{split}_{path.stem}",
        source="obman",
        side=side,
        fps=OBMAN_FPS,
        global_orient=global_orient[None],
        hand_pose=pose45[None].copy(),
        transl=transl[None],
        betas=betas,
        hand_template=None,
        object_name=sample_id if sample_id == class_id else f"{class_id}-{sample_id}",
        object_mesh=mesh,
        object_rotation=(flip @ rot_blender)[None],
        object_translation=(flip @ trans_blender)[None],
        joints=joints[None],
        synthetic=bool(meta.get("synthetic", False)),
    )
    return record.validate(path), scale


def _model_loader(hand_model: HandModel | None, hand_model_path: str | Path | None
                  ) -> Callable[[str], HandModel]:
    """side -> HandModel: ``hand_model`` for its own side, else loaded (float64) from
    ``hand_model_path`` once per side."""
    cache: dict[str, HandModel] = {} if hand_model is None else {hand_model.side: hand_model}

    def model_for_side(side: str) -> HandModel:
        if side not in cache:
            if hand_model_path is None:
                have = f"a {hand_model.side}-hand model" if hand_model is not None else "no hand model"
                raise ValueError(f"reading a {side} ObMan hand needs its hand model: got {have}; "
                                 "pass hand_model_path=<MANO_RIGHT.pkl> (the left model is its mirror)")
            cache[side] = load_hand_model(hand_model_path, side=side, dtype=torch.float64)
        return cache[side]

    return model_for_side


def read_obman_meta(path: str | Path, shapenet_root: str | Path | None = None, *,
                    hand_model: HandModel | None = None, hand_model_path: str | Path | None = None,
                    articulation: str = "hand_pose", max_fit_error: float | None = 0.01
                    ) -> tuple[SequenceRecord, float]:
    """Read one ObMan meta pickle into a one-frame record in the **OpenCV camera frame**.

    path: ``<root>/{split}/meta/{idx:08d}.pkl``. shapenet_root: the ShapeNetCore.v2 folder
    (real ObMan: the mesh is ``{shapenet_root}/{class_id}/{sample_id}/models/
    model_normalized.obj``); None: use ``obj_path`` (relative paths against ``<root>``).
    hand_model: the layer for the file's side (45-D, flat_hand_mean=True); else it is
    loaded from hand_model_path. articulation: ``'hand_pose'`` (its last 45 values, our
    writer's convention) or ``'pca_pose'`` (``pca_pose @ hands_components``).
    max_fit_error (m): the refit hand must reproduce the stored joints and vertices this
    well, else DataFormatError (None: no check).

    Returns (record, object_scale): joints (1,21,3) = ``coords_3d`` in our order; hand_pose
    (1,45); global_orient, transl (1,3) from :func:`fit_global_pose` on the joints;
    betas = ``shape``; object_rotation (1,3,3), object_translation (1,3) from
    ``affine_transform`` with the scale divided out, so the object's vertices are
    ``R (object_scale * v) + t`` for the mesh's vertices v.

    Raises DataFormatError naming the file (missing key, wrong shape, NaN, bad side,
    mesh not found, corrupt pickle), UnsafePickleError for a pickle that asks for code.
    """
    return _read(Path(path), shapenet_root, _model_loader(hand_model, hand_model_path),
                 articulation, max_fit_error)


def iter_obman(root: str | Path, split: str, *, shapenet_root: str | Path | None = None,
               hand_model: HandModel | None = None, hand_model_path: str | Path | None = None,
               articulation: str = "hand_pose", max_fit_error: float | None = 0.01,
               skip_bad: bool = False) -> Iterator[tuple[SequenceRecord, float]]:
    """Yield ``(record, object_scale)`` for ``root/{split}/meta/*.pkl`` in sorted order (see
    :func:`read_obman_meta` for the options). A bad file (DataFormatError or
    UnsafePickleError) raises, or with ``skip_bad`` is logged as a one-line warning and
    skipped. Files are read one at a time."""
    meta_dir = Path(root) / split / "meta"
    if not meta_dir.is_dir():
        raise FileNotFoundError(f"{meta_dir}: no ObMan meta folder")
    model_for_side = _model_loader(hand_model, hand_model_path)
    for path in sorted(meta_dir.glob("*.pkl")):
        try:
            item = _read(path, shapenet_root, model_for_side, articulation, max_fit_error)
        except (DataFormatError, UnsafePickleError) as exc:
            if not skip_bad:
                raise
            _log.warning("skipping bad ObMan file %s: %s", path, str(exc).replace("\n", " "))
            continue
        yield item
