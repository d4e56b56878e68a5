"""Static grasp synthesis on any object mesh with any MANO-format right hand.

An attempt: pick a surface point and an approach (the palm faces the surface, random roll
about its normal), place the palm at a grasp-type offset, back it off until the open
pre-shaped hand does not penetrate, then close the fingers link by link until contact
(GraspIt's auto-grasp): each finger's free joints flex together until one of its links
touches the object, which locks that link's joint and those before it; the remaining
joints go on. A grasp is kept only if the thumb and at least two other fingers touch
(closest vertex within ``contact_mm``) and no hand vertex is more than
``max_penetration_mm`` inside the object. Everything in the object's frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pipeline.data.records import StaticGrasp
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, minimal_rotation
from pipeline.hand.kinematic_tree import FINGER_CHAINS
from pipeline.hand.layer import HandModel
from pipeline.hand.pose_space import HandAxes, articulate_joints, hand_axes

DIGITS = ("thumb", "index", "middle", "ring", "pinky")
GRASP_TYPES = ("power", "precision", "tripod", "lateral")
# joint flexion limits (rad) per joint 1..15: MCP, PIP, DIP of each finger; thumb CMC, MCP, IP
_LIMITS_DEG = {"finger": (90.0, 110.0, 80.0), "thumb": (35.0, 60.0, 80.0)}
# per grasp type: palm offset range (m), thumb opposition range (deg), fingers that close to contact
_TYPE_SETTINGS = {
    "power": ((0.004, 0.012), (40.0, 70.0), DIGITS),
    "precision": ((0.025, 0.045), (45.0, 70.0), ("thumb", "index", "middle")),
    "tripod": ((0.018, 0.035), (40.0, 65.0), ("thumb", "index", "middle")),
    "lateral": ((0.008, 0.02), (0.0, 25.0), DIGITS),
}


@dataclass(frozen=True)
class GraspSettings:
    """contact_mm: a finger touches when its closest vertex is this near; touch_mm: the
    closing stops a link at this distance; max_penetration_mm: deepest allowed vertex;
    steps: closing increments per stage; attempts: tries per requested grasp."""

    contact_mm: float = 3.0
    touch_mm: float = 0.8
    max_penetration_mm: float = 2.0
    steps: int = 24
    attempts: int = 80


class GraspSynthesizer:
    """Grasps for one hand shape; reuse it across objects (it caches the rest-hand data)."""

    def __init__(self, model: HandModel, betas: np.ndarray, settings: GraspSettings = GraspSettings()):
        if model.side != "right":
            raise ValueError("grasps are synthesized with the right model; mirror them for the left")
        self.model = model
        self.settings = settings
        self.betas = np.asarray(betas, dtype=np.float64)
        self._betas_t = torch.as_tensor(self.betas, dtype=model.v_template.dtype)[None]
        rest = self._forward(np.zeros((1, 3)), np.zeros((1, 45)), np.zeros((1, 3)))
        self.rest_vertices, self.rest_joints = rest[0][0], rest[1][0]
        self.axes: HandAxes = hand_axes(self.rest_joints)
        dominant = model.weights.argmax(1).numpy()
        self.link_vertices = {j: np.nonzero(dominant == j)[0] for j in range(16)}
        self.digit_vertices = {d: np.concatenate([self.link_vertices[j] for j in FINGER_CHAINS[d][:3]])
                               for d in DIGITS}
        palm_normal = -self.axes.spread
        palm = self.link_vertices[0]
        palmar = palm[(self.rest_vertices[palm] - self.rest_joints[0]) @ palm_normal > 0.004]
        self.palm_normal = palm_normal
        self.palm_point = self.rest_vertices[palmar].mean(0)  # on the palmar surface, mid-palm
        self.root = self.rest_joints[0]

    def _forward(self, global_orient, hand_pose, transl):
        """Batched posing: (B,3), (B,45), (B,3) -> vertices (B,V,3), joints (B,21,3) numpy."""
        dtype = self.model.v_template.dtype
        b = len(global_orient)
        with torch.no_grad():
            out = self.model(torch.as_tensor(global_orient, dtype=dtype), torch.as_tensor(hand_pose, dtype=dtype),
                             betas=self._betas_t.expand(b, -1), transl=torch.as_tensor(transl, dtype=dtype))
        return out.vertices.double().numpy(), out.joints.double().numpy()

    def synthesize(self, field: ObjectField, points: np.ndarray, normals: np.ndarray,
                   rng: np.random.Generator, grasp_type: str | None = None,
                   min_normal_z: float | None = None, floor_z: float | None = None) -> dict | None:
        """One grasp, or None after ``attempts`` failures.

        points/normals (N,3): the object's surface sample (object frame); min_normal_z: only
        approach surface points whose outward normal has at least this z (e.g. not from
        below, for objects standing on a table); floor_z: a table top (object-frame z) the
        hand must stay above -- the fingers stop on it as on the object. Returns a dict with global_orient (3,),
        hand_pose (45,), transl (3,), vertices (V,3), joints (21,3), open_pose (45,),
        grasp_type, contact_point (3,), contact_normal (3,).
        """
        candidates = np.arange(len(points))
        if min_normal_z is not None:
            candidates = candidates[normals[:, 2] >= min_normal_z]
        if floor_z is not None:  # grasp the upper part: the lower one leaves no room for fingers
            height = points[:, 2].max() - floor_z
            candidates = candidates[points[candidates, 2] >= floor_z + 0.35 * height]
        if len(candidates) == 0:
            return None
        for _ in range(self.settings.attempts):
            kind = grasp_type or GRASP_TYPES[rng.integers(len(GRASP_TYPES))]
            i = candidates[rng.integers(len(candidates))]
            n = np.asarray(normals[i], dtype=np.float64)
            result = self._attempt(field, np.asarray(points[i], dtype=np.float64), n / np.linalg.norm(n), kind, rng,
                                   floor_z)
            if result is not None:
                return result
        return None

    def _clearance(self, field, verts: np.ndarray, floor_z: float | None) -> np.ndarray:
        """(...,V) distance of hand vertices to the object, or to the table if nearer."""
        d = field.fast_signed_distance(verts)
        return d if floor_z is None else np.minimum(d, verts[..., 2] - floor_z)

    def _attempt(self, field, point, normal, kind, rng, floor_z=None, candidates: int = 16):
        s = self.settings
        offset_range, opp_range, closing = _TYPE_SETTINGS[kind]
        spread = rng.normal(0.0, np.deg2rad(4.0), 4)
        opposition_target = np.deg2rad(rng.uniform(*opp_range))
        opposition = min(opposition_target, np.deg2rad(rng.uniform(0.0, 15.0)))  # thumb open while placing
        flex = np.zeros(15)
        flex[12] = np.deg2rad(rng.uniform(0, 10))  # thumb CMC pre-flexion
        if kind == "lateral":
            flex[:12] = _finger_flexion(rng.uniform(0.75, 0.95))  # fingers curled, thumb presses the index side
        open_pose = articulate_joints(self.axes, flex, spread, opposition)
        # palm faces the surface (hand-frame palm normal -> -normal); try several rolls about
        # it at once and keep the first whose open hand clears the object (and the table)
        align = minimal_rotation(self.palm_normal, -normal)
        rots = align @ axis_angle_to_matrix(self.palm_normal[None] * rng.uniform(-np.pi, np.pi, (candidates, 1)))
        orients = matrix_to_axis_angle(rots)
        palm_offset = np.einsum("kij,j->ki", rots, self.palm_point - self.root) + self.root
        offset = rng.uniform(*offset_range)
        chosen = None
        for _ in range(5):
            transls = point + normal * offset - palm_offset
            verts, _ = self._forward(orients, np.repeat(open_pose[None], candidates, 0), transls)
            clear = self._clearance(field, verts, floor_z).min(1)
            ok = np.nonzero(clear > -0.0005)[0]
            if len(ok):
                chosen = ok[np.argmin(clear[ok])]  # the roll that brings the hand nearest the surface
                break
            offset += 0.005
        if chosen is None:
            return None
        global_orient, transl = orients[chosen], transls[chosen]
        flex, opposition = self._close(field, global_orient, transl, flex, spread, opposition, opposition_target,
                                       closing, rng, floor_z)
        pose = articulate_joints(self.axes, flex, spread, opposition)
        verts, joints = self._forward(global_orient[None], pose[None], transl[None])
        d = field.signed_distance(verts[0])
        if d.min() < -s.max_penetration_mm * 1e-3:
            return None
        if floor_z is not None and verts[0][:, 2].min() < floor_z - 0.001:
            return None
        touching = [dig for dig in DIGITS if np.abs(d[self.digit_vertices[dig]]).min() <= s.contact_mm * 1e-3]
        if "thumb" not in touching or len(touching) < 3:
            return None
        return {"global_orient": global_orient, "hand_pose": pose, "transl": transl, "vertices": verts[0],
                "joints": joints[0], "open_pose": open_pose, "grasp_type": kind,
                "contact_point": point, "contact_normal": normal}

    def _close(self, field, global_orient, transl, flex, spread, opposition, opposition_target,
               closing, rng, floor_z=None):
        """Close each digit's free joints together until one of its links touches; repeat.

        The state is 16 values: flexion of joints 1..15 and (last) the thumb's opposition,
        which closes with the thumb's CMC. Returns (flexion (15,), opposition).
        """
        s = self.settings
        limits = np.zeros(16)
        for dig in DIGITS:
            lim = _LIMITS_DEG["thumb" if dig == "thumb" else "finger"]
            for k, joint in enumerate(FINGER_CHAINS[dig][:3]):
                limits[joint - 1] = np.deg2rad(lim[k])
        target = limits.copy()
        target[15] = opposition_target
        # fingers that do not close to contact relax to a random curl (still stopped by contact)
        for dig in DIGITS:
            if dig not in closing:
                for joint in FINGER_CHAINS[dig][:3]:
                    target[joint - 1] = limits[joint - 1] * rng.uniform(0.2, 0.6)
        # per digit: the state indices of each link's joint (the thumb's CMC link adds opposition)
        link_state = {dig: [[j - 1] for j in FINGER_CHAINS[dig][:3]] for dig in DIGITS}
        link_state["thumb"][0] = [15, FINGER_CHAINS["thumb"][0] - 1]
        free = {dig: [i for group in link_state[dig] for i in group] for dig in DIGITS}
        state = np.r_[flex, opposition]
        touch = s.touch_mm * 1e-3
        grid = np.linspace(0.0, 1.0, s.steps + 1)[1:]
        for _ in range(3):
            active = [dig for dig in DIGITS if free[dig]]
            if not active:
                break
            start = state.copy()

            def states_at(fractions: np.ndarray) -> np.ndarray:
                """fractions (K, len(active)) of the way to the targets -> states (K,16)."""
                out = np.repeat(start[None], len(fractions), 0)
                for a, dig in enumerate(active):
                    for i in free[dig]:
                        out[:, i] = start[i] + fractions[:, a] * (target[i] - start[i])
                return out

            links = [j for dig in active for j in FINGER_CHAINS[dig][:3]]
            subset = np.concatenate([self.link_vertices[j] for j in links])  # only these vertices matter
            bounds = np.cumsum([0] + [len(self.link_vertices[j]) for j in links])

            def link_distances(states: np.ndarray) -> dict[str, np.ndarray]:
                """states (K,16) -> per active digit (K,3) closest distance of each link."""
                poses = articulate_joints(self.axes, states[:, :15], spread, states[:, 15])
                k = len(states)
                verts, _ = self._forward(np.repeat(global_orient[None], k, 0), poses, np.repeat(transl[None], k, 0))
                dist = self._clearance(field, verts[:, subset], floor_z)
                per_link = np.stack([dist[:, bounds[i]:bounds[i + 1]].min(1) for i in range(len(links))], 1)
                return {dig: per_link[:, 3 * a:3 * a + 3] for a, dig in enumerate(active)}

            dists = link_distances(states_at(np.repeat(grid[:, None], len(active), 1)))
            lo = np.zeros(len(active))
            hi = np.full(len(active), np.inf)
            for a, dig in enumerate(active):
                hit = (dists[dig] <= touch).any(1)
                if hit.any():
                    b = int(np.argmax(hit))
                    lo[a], hi[a] = (grid[b - 1] if b > 0 else 0.0), grid[b]
                else:
                    lo[a] = 1.0
            hitting = np.isfinite(hi)
            for _ in range(4):  # bisection to 1/16 of a grid step
                if not hitting.any():
                    break
                mid = np.where(hitting, (lo + np.where(hitting, hi, 0.0)) / 2, lo)
                d_mid = link_distances(states_at(mid[None]))
                for a, dig in enumerate(active):
                    if hitting[a]:
                        if (d_mid[dig][0] <= touch).any():
                            hi[a] = mid[a]
                        else:
                            lo[a] = mid[a]
            state = states_at(lo[None])[0]
            d_hi = link_distances(states_at(np.where(hitting, hi, lo)[None])) if hitting.any() else None
            for a, dig in enumerate(active):
                if not hitting[a]:
                    free[dig] = []
                    continue
                touched = int(np.argmax(d_hi[dig][0] <= touch))  # most proximal touching link
                locked = {i for group in link_state[dig][: touched + 1] for i in group}
                free[dig] = [i for i in free[dig] if i not in locked]
        return state[:15], float(state[15])


def _finger_flexion(curl: float) -> np.ndarray:
    """(12,) flexion of joints 1..12 (the four fingers) at a common curl."""
    full = np.deg2rad([85.0, 100.0, 70.0])
    return np.tile(full * curl, 4)


def to_static_grasp(grasp: dict, object_name: str, object_mesh, betas: np.ndarray, side: str,
                    seed: int) -> StaticGrasp:
    """Wrap a synthesized grasp (right hand) as a StaticGrasp record."""
    return StaticGrasp(object_name, object_mesh, side, grasp["global_orient"], grasp["hand_pose"],
                       np.asarray(betas), grasp["transl"], grasp["vertices"], grasp["joints"],
                       grasp["grasp_type"], seed)
