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
from pipeline.hand.pose_space import HandAxes, articulate_joints, curl_flexion, hand_axes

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
    closing stops a link at this distance (pinch_touch_mm for tip pinches, whose thumb is also
    placed this near); max_penetration_mm: deepest allowed vertex;
    steps: closing increments per stage; attempts: tries per requested grasp;
    type_weights: the relative odds of each of :data:`GRASP_TYPES` (power, precision, tripod,
    lateral) when no type is asked for (equal: each drawn uniformly, as always);
    pinch_free_curl: (lo, hi) -- in a tip pinch the ring and pinky close toward a share of
    their flexion limits drawn from [lo, hi] per finger (still stopped by contact), as people
    leave them loosely curled; None: they close toward their limits (as always)."""

    contact_mm: float = 3.0
    touch_mm: float = 0.8
    pinch_touch_mm: float = 0.4
    max_penetration_mm: float = 2.0
    steps: int = 24
    attempts: int = 80
    type_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    pinch_free_curl: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        c = self.pinch_free_curl
        if c is not None and (len(c) != 2 or not 0.0 <= c[0] <= c[1] <= 1.0):
            raise ValueError(f"pinch_free_curl must be null or [lo, hi] with 0 <= lo <= hi <= 1; got {list(c)}")
        w = np.asarray(self.type_weights, np.float64)
        if w.shape != (len(GRASP_TYPES),) or not np.all(np.isfinite(w)) or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"type_weights must be {len(GRASP_TYPES)} non-negative odds ({', '.join(GRASP_TYPES)}), "
                             f"not all zero; got {list(self.type_weights)}")


def draw_grasp_type(rng: np.random.Generator, weights: tuple[float, ...]) -> str:
    """One of :data:`GRASP_TYPES` at the odds ``weights`` (equal odds draw ``rng.integers``,
    so the default keeps every earlier draw, and every byte, as it was)."""
    if len(set(weights)) == 1:
        return GRASP_TYPES[rng.integers(len(GRASP_TYPES))]
    w = np.asarray(weights, np.float64)
    return GRASP_TYPES[int(rng.choice(len(GRASP_TYPES), p=w / w.sum()))]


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
        pinch_weight = 0.0
        if floor_z is not None:  # grasp the upper part: the lower one leaves no room for fingers
            height = points[:, 2].max() - floor_z
            candidates = candidates[points[candidates, 2] >= floor_z + 0.35 * height]
            pinch_weight = pinch_share(points, floor_z)
        if len(candidates) == 0 and pinch_weight == 0.0:
            return None
        for _ in range(self.settings.attempts):
            if grasp_type is not None:
                kind = grasp_type
            elif pinch_weight > 0.0 and (len(candidates) == 0 or rng.random() < pinch_weight):
                kind = "pinch"
            else:
                kind = draw_grasp_type(rng, self.settings.type_weights)
            if kind == "pinch":
                if floor_z is None:
                    raise ValueError("pinch grasps are made from above an object on a table: give floor_z")
                result = self._attempt_pinch(field, points, normals, rng, floor_z)
            else:
                if len(candidates) == 0:
                    continue
                i = candidates[rng.integers(len(candidates))]
                n = np.asarray(normals[i], dtype=np.float64)
                result = self._attempt(field, np.asarray(points[i], dtype=np.float64), n / np.linalg.norm(n), kind,
                                       rng, floor_z)
            if result is not None:
                return result
        return None

    def _clearance(self, field, verts: np.ndarray, floor_z: float | None) -> np.ndarray:
        """(...,V) distance of hand vertices to the object, or to the table if nearer; the
        table counts 0.5 mm nearer than it is, so the -0.5 mm placement slack never lets a
        vertex under the table top."""
        d = field.fast_signed_distance(verts)
        return d if floor_z is None else np.minimum(d, verts[..., 2] - floor_z - 0.0005)

    def _attempt(self, field, point, normal, kind, rng, floor_z=None, candidates: int = 16):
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
        return self._finish(field, orients[chosen], transls[chosen], flex, spread, opposition, opposition_target,
                            closing, rng, floor_z, open_pose, kind, point, normal)

    def _attempt_pinch(self, field, points, normals, rng, floor_z: float, candidates: int = 16) -> dict | None:
        """A tip pinch from above: palm down, thumb on one side of the object, index and
        middle on the opposite side, the tips between the table and the object's top.

        Picks a side point ``a`` (near-horizontal normal, in the object's top 4 cm), the
        opposite side ``b`` along the inward horizontal, and pre-shapes whose thumb-to-fingers
        gap exceeds the width |b - a| by 8-30 mm; places the tips' midpoint at the middle of
        ``ab`` with the palm facing down (tilted up to 25 deg about ``ab``), raising the hand
        until the open pre-shape clears the object and the table, then closes as usual.
        """
        pair = pinch_pair(points, normals, rng, floor_z)
        if pair is None:
            return None
        a, b = pair
        u = b - a
        u[2] = 0.0
        width = float(np.linalg.norm(b - a))
        u /= np.linalg.norm(u)
        d = np.deg2rad
        curl = rng.uniform(0.15, 0.55, candidates)
        # ring and pinky curl less than index and middle, so their tips stay higher, off the table
        curls = np.stack([curl, curl, curl * rng.uniform(0.2, 0.9, candidates), curl * rng.uniform(0.2, 0.9, candidates)], 1)
        thumb_flex = np.stack([rng.uniform(0, d(10), candidates), rng.uniform(d(5), d(20), candidates),
                               rng.uniform(d(5), d(25), candidates)], 1)
        flex = curl_flexion(curls, thumb_flex)
        spread = rng.normal(0.0, d(3.0), (candidates, 4))
        opposition = rng.uniform(d(45), d(70), candidates)
        open_poses = articulate_joints(self.axes, flex, spread, opposition)
        zero = np.zeros((candidates, 3))
        _, rest = self._forward(zero, open_poses, zero)
        thumb, fingers = rest[:, 16], (rest[:, 17] + rest[:, 18]) / 2
        gap = np.linalg.norm(fingers - thumb, axis=1)
        keep = np.nonzero((gap >= width + 0.008) & (gap <= width + 0.03))[0]
        if len(keep) == 0:
            return None
        k = len(keep)
        # hand frame: e1 thumb -> fingers, e3 out of the palm; world: E1 = +-u, E3 = down, tilted about E1
        e1 = (fingers - thumb)[keep] / gap[keep, None]
        e3 = self.palm_normal - (e1 @ self.palm_normal)[:, None] * e1
        e3 /= np.linalg.norm(e3, axis=1, keepdims=True)
        hand = np.stack([e1, np.cross(e3, e1), e3], 2)                     # (k,3,3) columns
        big_e1 = np.where(rng.random(k)[:, None] < 0.5, u, -u)
        tilt = axis_angle_to_matrix(big_e1 * rng.uniform(-d(25), d(25), (k, 1)))
        big_e3 = np.einsum("kij,j->ki", tilt, np.array([0.0, 0.0, -1.0]))
        world = np.stack([big_e1, np.cross(big_e3, big_e1), big_e3], 2)
        rots = world @ hand.transpose(0, 2, 1)
        orients = matrix_to_axis_angle(rots)
        mid = (thumb[keep] + fingers[keep]) / 2
        target = (a + b) / 2 + np.array([0.0, 0.0, rng.uniform(-0.002, 0.004)])
        target[2] = max(target[2], floor_z + 0.007)
        base = target - self.root - np.einsum("kij,kj->ki", rots, mid - self.root)
        chosen = None
        for step in range(6):
            transls = base + np.array([0.0, 0.0, 0.004 * step])
            verts, _ = self._forward(orients, open_poses[keep], transls)
            clear = self._clearance(field, verts, floor_z).min(1)
            ok = np.nonzero(clear > -0.0005)[0]
            if len(ok):
                chosen = ok[np.argmin(clear[ok])]
                break
        if chosen is None:
            return None
        c = keep[chosen]
        # slide the hand along thumb -> fingers until the thumb rests pinch_touch_mm from the object
        transl, thumb = transls[chosen], self.digit_vertices["thumb"]
        for _ in range(2):
            gap_thumb = field.signed_distance(verts[chosen, thumb] + (transl - transls[chosen])).min()
            transl = transl + (gap_thumb - self.settings.pinch_touch_mm * 1e-3) * big_e1[chosen]
        verts, _ = self._forward(orients[chosen][None], open_poses[c][None], transl[None])
        if self._clearance(field, verts[0], floor_z).min() < -0.0005:
            return None
        # the fingers close toward their flexion limits onto the far side (ring and pinky
        # toward a drawn share of them with pinch_free_curl); the thumb stays
        state = np.r_[flex[c], opposition[c]]
        target = state.copy()
        limits = np.deg2rad(_LIMITS_DEG["finger"])
        curl = self.settings.pinch_free_curl
        for dig in ("index", "middle", "ring", "pinky"):
            share = 1.0 if curl is None or dig in ("index", "middle") else rng.uniform(*curl)
            target[[j - 1 for j in FINGER_CHAINS[dig][:3]]] = limits * share
        return self._finish(field, orients[chosen], transl, flex[c], spread[c], float(opposition[c]),
                            float(opposition[c]), DIGITS, rng, floor_z, open_poses[c], "pinch",
                            (a + b) / 2, -big_e3[chosen], target, self.settings.pinch_touch_mm)

    def _finish(self, field, global_orient, transl, flex, spread, opposition, opposition_target, closing, rng,
                floor_z, open_pose, kind, point, normal, target: np.ndarray | None = None,
                touch_mm: float | None = None) -> dict | None:
        """Close the placed open hand (see :meth:`_close`) and keep the grasp if it meets the
        acceptance rule."""
        s = self.settings
        flex, opposition = self._close(field, global_orient, transl, flex, spread, opposition, opposition_target,
                                       closing, rng, floor_z, target, touch_mm)
        pose = articulate_joints(self.axes, flex, spread, opposition)
        verts, joints = self._forward(global_orient[None], pose[None], transl[None])
        d = field.signed_distance(verts[0])
        if d.min() < -s.max_penetration_mm * 1e-3:
            return None
        if floor_z is not None and verts[0][:, 2].min() < floor_z:  # nothing under the table top
            return None
        touching = [dig for dig in DIGITS if np.abs(d[self.digit_vertices[dig]]).min() <= s.contact_mm * 1e-3]
        if "thumb" not in touching or len(touching) < 3:
            return None
        return {"global_orient": global_orient, "hand_pose": pose, "transl": transl, "vertices": verts[0],
                "joints": joints[0], "open_pose": open_pose, "grasp_type": kind,
                "contact_point": point, "contact_normal": normal}

    def _close(self, field, global_orient, transl, flex, spread, opposition, opposition_target,
               closing, rng, floor_z=None, target: np.ndarray | None = None, touch_mm: float | None = None):
        """Close each digit's free joints together until one of its links touches; repeat.

        The state is 16 values: flexion of joints 1..15 and (last) the thumb's opposition,
        which closes with the thumb's CMC. ``target`` (16,): the state the digits close
        toward; by default the joint limits (``opposition_target`` for the opposition) for
        the ``closing`` digits and a random relaxed curl for the others. Returns (flexion
        (15,), opposition). ``touch_mm``: the stopping distance, default ``settings.touch_mm``.
        """
        s = self.settings
        limits = np.zeros(16)
        for dig in DIGITS:
            lim = _LIMITS_DEG["thumb" if dig == "thumb" else "finger"]
            for k, joint in enumerate(FINGER_CHAINS[dig][:3]):
                limits[joint - 1] = np.deg2rad(lim[k])
        if target is None:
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
        touch = (s.touch_mm if touch_mm is None else touch_mm) * 1e-3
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


def pinch_share(points: np.ndarray, floor_z: float) -> float:
    """Share of grasp attempts that are tip pinches from above, for an object resting on a
    table top at ``floor_z``: 0.8 for low (under 3 cm) or narrow (under 6 cm across,
    horizontally) objects, which the palm grasps cannot surround without the table; 0.2
    otherwise. points (N,3) the surface sample, object frame, metres."""
    height = points[:, 2].max() - floor_z
    extent = points[:, :2].max(0) - points[:, :2].min(0)
    return 0.8 if height < 0.03 or extent.min() < 0.06 else 0.2


def pinch_pair(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator, floor_z: float,
               max_width: float = 0.06, tube: float = 0.004) -> tuple[np.ndarray, np.ndarray] | None:
    """Two opposite side points (a, b) (3,) to pinch, or None.

    ``a``: a random sample point with a near-horizontal normal (|n_z| < 0.6), at least 3 mm
    above the table and within the object's top 4 cm; ``b``: the nearest sample point along
    the inward horizontal from ``a`` (within ``tube`` of that line, facing the other way,
    2 mm to ``max_width`` away). points/normals (N,3), object frame, metres.
    """
    top = points[:, 2].max()
    side = np.nonzero((np.abs(normals[:, 2]) < 0.6) & (points[:, 2] >= max(floor_z + 0.003, top - 0.04)))[0]
    if len(side) == 0:
        return None
    i = side[rng.integers(len(side))]
    a, n = points[i], normals[i].astype(np.float64)
    inward = -np.array([n[0], n[1], 0.0])
    inward /= np.linalg.norm(inward)
    rel = points - a
    along = rel @ inward
    off = np.linalg.norm(rel - along[:, None] * inward, axis=1)
    hit = np.nonzero((along > 0.002) & (along < max_width) & (off < tube) & (normals @ inward > 0.3))[0]
    if len(hit) == 0:
        return None
    j = hit[np.argmin(along[hit])]
    return np.asarray(a, dtype=np.float64), np.asarray(points[j], dtype=np.float64)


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
