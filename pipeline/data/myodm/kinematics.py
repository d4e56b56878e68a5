"""The MyoHand's forward kinematics (MuJoCo) to the 21 joints in MANO order, and the object's pose.

The correspondence (``MANO_FROM_MYOHAND``; MANO's 16 joints then the tips thumb, index,
middle, ring, pinky): each MANO joint is the origin of the MyoHand body that its hinge(s)
rotate -- every MyoHand joint sits at its body's origin, which :func:`check_correspondence`
verifies on the loaded model together with the parent chains -- and each tip is the
fingertip site of that finger's distal phalanx:

=========  ============================================  ==================
MANO       MyoHand bodies (base to distal)               tip site
=========  ============================================  ==================
wrist      ``lunate`` (the wrist's deviation/flexion)
index      ``proxph2``, ``midph2``, ``distph2``          ``IFtip``
middle     ``proxph3``, ``midph3``, ``distph3``          ``MFtip``
pinky      ``proxph5``, ``midph5``, ``distph5``          ``LFtip``
ring       ``proxph4``, ``midph4``, ``distph4``          ``RFtip``
thumb      ``firstmc``, ``proximal_thumb``, ``distal_thumb``  ``THtip``
=========  ============================================  ==================

The hand model is myosuite's ``myohand_tabletop.xml`` (the MyoHand with its 29 qpos: the
arm's slides ARTx/y/z and hinges ARRx/y/z, then the hand's 23 angles), which is what the
takes' ``robot`` arrays drive. The object is not needed for the hand's kinematics: its pose
comes from the take, in the frame ``myohand_object.xml`` places it in -- its body's ``pos``
(0, 0, 0.035) plus the take's position for the slide joints, and the take's quaternion
(:func:`object_pose`; equal to MuJoCo's ``xpos``/``xquat`` of that model to 1e-12, tested).
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import mujoco
import numpy as np

from pipeline.data.records import DataFormatError
from pipeline.geometry.rotations import quaternion_to_matrix

TABLETOP_XML = "myohand_tabletop.xml"
OBJECT_PLACEHOLDER = "OBJECT_NAME"

# MANO joint -> MyoHand body (16 joints) in MANO's order, then the five tip sites (thumb, index, middle, ring, pinky)
MANO_BODIES = ("lunate",
               "proxph2", "midph2", "distph2",
               "proxph3", "midph3", "distph3",
               "proxph5", "midph5", "distph5",
               "proxph4", "midph4", "distph4",
               "firstmc", "proximal_thumb", "distal_thumb")
MANO_TIP_SITES = ("THtip", "IFtip", "MFtip", "RFtip", "LFtip")
TIP_BODIES = ("distal_thumb", "distph2", "distph3", "distph4", "distph5")
MANO_FROM_MYOHAND = MANO_BODIES + MANO_TIP_SITES


class MyoHandModelError(DataFormatError):
    """The MuJoCo model does not have the bodies, joints or sites the correspondence needs."""


def load_myohand(model_dir: str | Path) -> mujoco.MjModel:
    """The MyoHand model ``<model_dir>/myohand_tabletop.xml`` (myosuite's ``envs/myo/assets/hand``),
    checked against the correspondence (:func:`check_correspondence`)."""
    path = Path(model_dir) / TABLETOP_XML
    if not path.is_file():
        raise MyoHandModelError(f"{path}: MyoHand model not found")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise MyoHandModelError(f"{path}: MuJoCo cannot load it ({exc})") from None
    check_correspondence(model, path)
    return model


def _ancestors(model: mujoco.MjModel, body: int) -> list[int]:
    out = []
    while body > 0:
        body = int(model.body_parentid[body])
        out.append(body)
    return out


def check_correspondence(model: mujoco.MjModel, source: str | Path = "the MyoHand model") -> None:
    """Refuse a model where the correspondence does not hold: every body and site named;
    qpos of 29; every hand joint of the 16 bodies at its body's origin (so the body's origin
    is the joint's centre); the bodies of each finger a parent chain below the wrist body
    (MANO's tree); each tip site on its finger's distal body."""
    names = {model.body(i).name for i in range(model.nbody)}
    missing = [b for b in MANO_BODIES if b not in names]
    sites = {model.site(i).name for i in range(model.nsite)}
    missing += [s for s in MANO_TIP_SITES if s not in sites]
    if missing:
        raise MyoHandModelError(f"{source}: no body or site {', '.join(missing)}")
    if model.nq != 29:
        raise MyoHandModelError(f"{source}: {model.nq} qpos, the takes drive 29")
    ids = [model.body(b).id for b in MANO_BODIES]
    for j in range(model.njnt):
        if int(model.jnt_bodyid[j]) in ids and np.abs(model.jnt_pos[j]).max() > 1e-9:
            raise MyoHandModelError(f"{source}: joint {model.joint(j).name} is not at its body's origin")
    parents_16 = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
    for k in range(1, 16):
        up = _ancestors(model, ids[k])
        expected = ids[parents_16[k]]
        direct = parents_16[k] != 0
        if (direct and up[0] != expected) or (not direct and expected not in up):
            raise MyoHandModelError(f"{source}: body {MANO_BODIES[k]} is not below {MANO_BODIES[parents_16[k]]}")
    for site, body in zip(MANO_TIP_SITES, TIP_BODIES):
        if model.body(int(model.site(site).bodyid[0])).name != body:
            raise MyoHandModelError(f"{source}: site {site} is not on body {body}")


def myohand_joints(model: mujoco.MjModel, robot: np.ndarray) -> np.ndarray:
    """The 21 MANO-order joints of the MyoHand posed at each row of ``robot`` (T,29) qpos
    (m, rad) -> (T,21,3) m, MuJoCo's world frame (z up)."""
    robot = np.asarray(robot, np.float64)
    if robot.ndim != 2 or robot.shape[1] != model.nq:
        raise ValueError(f"robot must have shape (T, {model.nq}), got {robot.shape}")
    data = mujoco.MjData(model)
    bodies = [model.body(b).id for b in MANO_BODIES]
    sites = [model.site(s).id for s in MANO_TIP_SITES]
    out = np.empty((len(robot), 21, 3))
    for t, q in enumerate(robot):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[t, :16] = data.xpos[bodies]
        out[t, 16:] = data.site_xpos[sites]
    return out


def object_body_offset(object_xml: str | Path) -> np.ndarray:
    """The ``pos`` (3,) m of the object body (named ``OBJECT_NAME``) in myosuite's
    ``myohand_object.xml``: where the take's object position (its slide joints) starts."""
    path = Path(object_xml)
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as exc:
        raise MyoHandModelError(f"{path}: unreadable model ({exc})") from None
    for body in root.iter("body"):
        if body.get("name") == OBJECT_PLACEHOLDER:
            return np.array([float(v) for v in body.get("pos", "0 0 0").split()], np.float64)
    raise MyoHandModelError(f"{path}: no body named {OBJECT_PLACEHOLDER}")


def object_pose(position: np.ndarray, quaternion: np.ndarray, body_offset: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The object's world pose per frame from a take: position (T,3) m, quaternion (T,4)
    (w,x,y,z), body_offset (3,) m -> rotations (T,3,3), translations (T,3): a point p of the
    object's mesh (myosuite's STL, its own frame) is at ``R_t p + t_t``."""
    return quaternion_to_matrix(np.asarray(quaternion, np.float64)), np.asarray(position, np.float64) + body_offset
