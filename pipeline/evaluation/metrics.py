"""The four hand-object metrics: MPJPE, penetration depth, intersection volume, contact IoU.

Definitions (docs/design.md, "Evaluation"):

- MPJPE (mm): mean Euclidean error over the 21 joints and all frames; MPJPE-20 (mm) the same
  over the 20 predicted joints (joint 0, the wrist, is an input of the method and scores 0 by
  construction).
- PD (mm): per frame the largest depth of the hand's vertices inside the object (0 if none);
  mean over frames.
- IV (cm^3): voxels of a lattice at ``pitch`` (object frame, centres at ``(k + 1/2) pitch``)
  whose centres lie inside both the sealed hand and the object; mean over frames. A frame
  whose meshes neither cross (FCL) nor contain one another has IV = 0 exactly and no voxels
  are tested.
- Contact map: object vertex in contact when it lies inside the sealed hand or within
  ``threshold`` (2 mm) of the hand's surface (a penetrating hand touches the object where
  it penetrates, so inside counts). C-IoU (%): IoU of predicted vs ground-truth maps, mean
  over the frames where the GROUND-TRUTH map has a contact (NaN when there is none): one
  frame set for every prediction of the same ground truth, so variants compare like with
  like (a prediction touching the object where the ground truth does not is penalized only
  in the frames the ground truth touches it).

All hand arrays are in the **object's frame** unless a function says otherwise
(:func:`pipeline.geometry.object_frame.to_object_frame`); metres in, the unit named by the function out. Every metric
returns ``(mean, per_frame)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pipeline.evaluation.collision import mesh_collision_object, meshes_collide
from pipeline.evaluation.inside import points_inside_mesh
from pipeline.evaluation.seal import seal_hand
from pipeline.geometry.object_field import ObjectField
from pipeline.geometry.object_frame import to_object_frame

CONTACT_THRESHOLD = 0.002
CIOU_FRAME_SET = "ground-truth contact frames"  # the frames every C-IoU mean is over (see contact_iou_pct)
IV_PITCH = 0.005
FIELD_REACH = 0.03  # m: beyond this from the object's box, the box distance is bound enough


def mpjpe_mm(pred_joints: np.ndarray, gt_joints: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean per-joint position error. (T,J,3), (T,J,3) metres -> (mean mm, per frame (T,) mm)."""
    per_frame = np.linalg.norm(pred_joints - gt_joints, axis=-1).mean(-1) * 1e3
    return float(per_frame.mean()), per_frame


def mpjpe20_mm(pred_joints: np.ndarray, gt_joints: np.ndarray) -> tuple[float, np.ndarray]:
    """MPJPE over the 20 predicted joints: (T,21,3), (T,21,3) metres, joint 0 (the wrist, an
    input) left out -> (mean mm, per frame (T,) mm)."""
    return mpjpe_mm(pred_joints[:, 1:], gt_joints[:, 1:])


def contact_iou_pct(pred_maps: np.ndarray, gt_maps: np.ndarray) -> tuple[float, np.ndarray]:
    """C-IoU of contact maps (T,N) bool -> (mean %, per frame (T,) %, NaN where the
    ground-truth map has no contact); the mean is over the ground-truth contact frames (NaN
    if there are none), the same frames for every prediction."""
    union = (pred_maps | gt_maps).sum(1)
    inter = (pred_maps & gt_maps).sum(1)
    per_frame = np.full(len(union), np.nan)
    has = gt_maps.any(1)
    per_frame[has] = 100.0 * inter[has] / union[has]
    return (float(per_frame[has].mean()) if has.any() else float("nan")), per_frame


@dataclass
class ObjectGeometry:
    """One object mesh prepared once for the metrics (its own frame, metres): its
    :class:`ObjectField` plus what only PD, IV and the contact maps need (FCL BVH, connected
    components, voxel occupancies).

    ``field`` answers exact signed distances and, from a grid at ``grid_pitch``, fast ones
    that are off by at most ``grid_error = sqrt(3) grid_pitch`` (trilinear interpolation of
    a 1-Lipschitz function); ``collision`` is its FCL BVH. Voxel occupancies for the IV are
    computed on first use per pitch and kept.
    """

    vertices: np.ndarray
    faces: np.ndarray
    watertight: bool
    field: ObjectField
    grid_error: float
    collision: object
    bounds: np.ndarray
    components: list = field(repr=False)
    component_bounds: np.ndarray = field(repr=False)
    _occupancy: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, watertight: bool | None = None,
                  grid_pitch: float = 0.003) -> "ObjectGeometry":
        """Prepare ``mesh`` (its vertices in its own frame, metres); ``watertight`` defaults
        to trimesh's check (not watertight: signs from the closest triangle's normal)."""
        watertight = bool(mesh.is_watertight) if watertight is None else watertight
        error = float(np.sqrt(3.0) * grid_pitch)
        fld = ObjectField(mesh, watertight, grid_pitch=grid_pitch if watertight else None,
                          grid_margin=2 * error + grid_pitch)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        _, label = connected_components(coo_matrix(
            (np.ones(faces.size), (np.repeat(faces[:, 0], 3), faces.ravel())), shape=(len(vertices),) * 2), directed=False)
        used = np.unique(faces)
        components = [used[label[used] == k] for k in np.unique(label[used])]
        component_bounds = np.array([[vertices[c].min(0), vertices[c].max(0)] for c in components]).reshape(-1, 2, 3)
        return cls(vertices, faces, watertight, fld, error, mesh_collision_object(vertices, faces),
                   np.stack([vertices.min(0), vertices.max(0)]), components, component_bounds)

    def voxel_occupancy(self, pitch: float) -> tuple[np.ndarray, np.ndarray]:
        """(k0 (3,) int, occupied (nx,ny,nz) bool): lattice cells ``k0 + index`` (centres
        ``(k + 1/2) pitch``) over the object's bounds whose centre is inside the object."""
        key = float(pitch)
        if key not in self._occupancy:
            k0 = np.ceil(self.bounds[0] / pitch - 0.5).astype(int)
            k1 = np.floor(self.bounds[1] / pitch - 0.5).astype(int)
            shape = np.maximum(k1 - k0 + 1, 0)
            axes = [(k0[i] + np.arange(shape[i]) + 0.5) * pitch for i in range(3)]
            centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
            self._occupancy[key] = (k0, self.field.inside(centres) if centres.size else np.zeros(shape, bool))
        return self._occupancy[key]


def _signed_distances(obj: ObjectGeometry, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances of points (T,V,3) to the object, exact where they could be inside
    or on it. Returns (exact (T,V) with NaN where not computed, lower bound of |d| (T,V));
    a NaN entry is certainly outside the object.

    The distance to the object's bounding box bounds every point's distance from below;
    points farther than ``FIELD_REACH`` from the box keep that bound (they matter to no
    metric), nearer ones get the grid's bound, and those the grid cannot place outside get
    the exact distance."""
    exact = np.full(points.shape[:-1], np.nan)
    gap = np.maximum(np.maximum(obj.bounds[0] - points, points - obj.bounds[1]), 0.0)
    lower = np.sqrt(np.einsum("...i,...i->...", gap, gap))
    if obj.watertight:
        close = lower <= FIELD_REACH
        approx = obj.field.fast_signed_distance(points[close])
        lower[close] = np.maximum(approx - obj.grid_error, 0.0)
        near = np.zeros(lower.shape, bool)
        near[close] = approx <= obj.grid_error
    else:  # the normal-sign heuristic is not Lipschitz: outside the bounds is the only safe cut
        near = lower <= 0.0
    if near.any():
        exact[near] = obj.field.signed_distance(points[near])
        lower[near] = np.abs(exact[near])
    return exact, lower


def _distance_scene(vertices: np.ndarray, faces: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """Ray-casting scene of a few triangles (only the vertices they use), for distances."""
    used, local = np.unique(faces, return_inverse=True)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices[used], dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(local.reshape(-1, 3), dtype=np.uint32)))
    return scene


def _in_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.all((points >= lo) & (points <= hi), 1))


def _iv_cells(obj: ObjectGeometry, lo: np.ndarray, hi: np.ndarray, pitch: float) -> np.ndarray:
    """Centres (N,3) of the object's occupied voxels at ``pitch`` inside the box lo..hi (3,):
    the only cells that can be inside both the object and a hand with those bounds."""
    k0, occupied = obj.voxel_occupancy(pitch)
    lo = np.maximum(np.ceil(lo / pitch - 0.5).astype(int) - k0, 0)
    hi = np.minimum(np.floor(hi / pitch - 0.5).astype(int) - k0 + 1, occupied.shape)
    if np.any(hi <= lo):
        return np.zeros((0, 3))
    return (np.argwhere(occupied[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]) + lo + k0 + 0.5) * pitch


@dataclass
class FrameMetrics:
    """Per-frame results of :func:`hand_object_metrics` (T frames, N object vertices):
    pd_mm (T,); iv_cm3 (T,) and collides (T,) bool (None when IV is not asked);
    contacts (T,N) bool (None when not asked)."""

    pd_mm: np.ndarray
    iv_cm3: np.ndarray | None
    collides: np.ndarray | None
    contacts: np.ndarray | None


def _unique_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(edges (E,2) undirected vertex pairs, face_edges (F,3) ids into edges) of faces (F,3)."""
    n = int(faces.max()) + 1
    half = np.sort(np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], 1).reshape(-1, 2), 1)
    keys, inverse = np.unique(half[:, 0] * n + half[:, 1], return_inverse=True)
    return np.stack([keys // n, keys % n], 1), inverse.reshape(-1, 3)


def _longest_edges(vertices: np.ndarray, edges: np.ndarray, face_edges: np.ndarray) -> np.ndarray:
    """Longest edge (T,F) metres of each face, vertices (T,V,3), from :func:`_unique_edges`."""
    by_vertex = np.ascontiguousarray(vertices.transpose(1, 0, 2))  # (V,T,3): gathers copy whole rows
    d = by_vertex[edges[:, 0]] - by_vertex[edges[:, 1]]
    length = np.sqrt(np.einsum("eti,eti->et", d, d))
    return np.maximum(np.maximum(length[face_edges[:, 0]], length[face_edges[:, 1]]), length[face_edges[:, 2]]).T


def _frame(obj: ObjectGeometry, verts: np.ndarray, faces: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           longest: np.ndarray, worst: np.ndarray, hand_inside: bool, want_contacts: bool, iv_pitch: float | None,
           threshold: float) -> tuple[np.ndarray | None, bool, float]:
    """(contact map (N,) or None, collides, IV cm^3) of one frame; see hand_object_metrics.

    verts (V,3), faces (F,3): the sealed hand, lo, hi (3,) its bounds; longest (F,) longest edge of each face; worst
    (F,) largest lower bound over its vertices of the distance to the object surface;
    hand_inside: some hand vertex is inside the object.

    Every hand point within ``threshold`` of the object surface lies on a face whose vertices
    are all within its longest edge L + threshold of that surface (the "band"); the faces
    that can cross the surface are those within L. With no band face the surfaces neither
    touch nor cross, and the only remaining overlap is containment of a whole part.
    Distances use a scene of the band's triangles alone (no other face comes within
    ``threshold`` of the object); the points tested against the hand's inside (object
    vertices, voxel centres) all lie in the hand's box and go in one
    :func:`points_inside_mesh` call, which casts rays through the triangles near them only.
    """
    contact = np.zeros(len(obj.vertices), bool) if want_contacts else None
    band = np.flatnonzero(worst <= longest + threshold)
    if len(band) == 0:
        # no surface within reach: an object component lies wholly inside the hand or not at all
        fits = np.all((obj.component_bounds[:, 0] >= lo) & (obj.component_bounds[:, 1] <= hi), 1)
        maybe = [obj.components[k] for k in np.flatnonzero(fits)]
        if not maybe and not hand_inside:
            return contact, False, 0.0
        cells = _iv_cells(obj, lo, hi, iv_pitch) if iv_pitch is not None else np.zeros((0, 3))
        inside = points_inside_mesh(verts, faces, np.concatenate([obj.vertices[[c[0] for c in maybe]], cells]))
        held = [c for c, k in zip(maybe, inside) if k]
        if want_contacts:
            for c in held:
                contact[c] = True
        collides = hand_inside or bool(held)
        return contact, collides, (int(inside[len(maybe):].sum()) * iv_pitch**3 * 1e6 if collides and iv_pitch else 0.0)
    crossing = band[worst[band] <= longest[band]]
    if hand_inside:
        collides = True
    elif len(crossing):
        used, local = np.unique(faces[crossing], return_inverse=True)
        collides = meshes_collide(mesh_collision_object(verts[used], local.reshape(-1, 3)), obj.collision)
    else:
        collides = False
    if not want_contacts and not collides:
        return contact, False, 0.0
    inner = np.zeros(0, np.int64)
    if want_contacts:
        # a point within threshold of a band face is within threshold + L/sqrt(3) of one of
        # its vertices (no point of a triangle is farther than L/sqrt(3) from all three);
        # within threshold of a vertex it is in contact outright
        band_vertices = verts[np.unique(faces[band])]
        reach = threshold + float(longest[band].max()) / np.sqrt(3.0)
        sel = _in_box(obj.vertices, band_vertices.min(0) - reach, band_vertices.max(0) + reach)
        if len(sel):
            dist, _ = cKDTree(band_vertices).query(obj.vertices[sel], distance_upper_bound=reach)
            contact[sel[dist <= threshold]] = True
            ask = sel[np.isfinite(dist) & (dist > threshold)]
            if len(ask):
                pts = o3d.core.Tensor(np.ascontiguousarray(obj.vertices[ask], dtype=np.float32))
                contact[ask] = _distance_scene(verts, faces[band]).compute_distance(pts).numpy() <= threshold
        if collides:  # object vertices inside the hand touch it too
            inner = _in_box(obj.vertices, lo, hi)
            inner = inner[~contact[inner]]
    if not collides:
        return contact, False, 0.0
    cells = _iv_cells(obj, lo, hi, iv_pitch) if iv_pitch is not None else np.zeros((0, 3))
    inside = points_inside_mesh(verts, faces, np.concatenate([obj.vertices[inner], cells]))
    if want_contacts:
        contact[inner[inside[:len(inner)]]] = True
    return contact, True, (int(inside[len(inner):].sum()) * iv_pitch**3 * 1e6 if iv_pitch else 0.0)


def hand_object_metrics(obj: ObjectGeometry, hand_vertices: np.ndarray, hand_faces: np.ndarray, *,
                        contacts: bool = True, iv_pitch: float | None = IV_PITCH,
                        threshold: float = CONTACT_THRESHOLD) -> FrameMetrics:
    """PD, IV and the contact maps of a hand sequence against one object, in one pass.

    hand_vertices (T,V,3) metres in the object's frame; hand_faces (F,3) (holes, e.g.
    MANO's wrist, are sealed here; PD uses the V original vertices); iv_pitch: voxel pitch
    (m), None to skip IV; threshold (m): contact distance. The IV of a frame is computed
    only when the hand and object collide: their triangles cross (FCL, on the hand's
    triangles that can reach the surface) or one contains a part of the other.
    """
    n_orig = hand_vertices.shape[1]
    verts, faces = seal_hand(hand_vertices, hand_faces)
    exact, lower = _signed_distances(obj, verts)
    pd = np.where(np.isnan(exact[:, :n_orig]), 0.0, np.maximum(-exact[:, :n_orig], 0.0)).max(1) * 1e3
    hand_inside = (exact < 0).any(1)
    box_lo, box_hi = verts.min(1), verts.max(1)
    longest = _longest_edges(verts, *_unique_edges(faces))
    worst = np.maximum(np.maximum(lower[:, faces[:, 0]], lower[:, faces[:, 1]]), lower[:, faces[:, 2]])
    t = len(verts)
    maps = np.zeros((t, len(obj.vertices)), bool) if contacts else None
    iv = np.zeros(t) if iv_pitch is not None else None
    collides = np.zeros(t, bool)
    for i in range(t):
        frame_map, collides[i], volume = _frame(obj, verts[i], faces, box_lo[i], box_hi[i], longest[i], worst[i], bool(hand_inside[i]),
                                                contacts, iv_pitch, threshold)
        if contacts:
            maps[i] = frame_map
        if iv_pitch is not None:
            iv[i] = volume
    return FrameMetrics(pd, iv, collides if iv_pitch is not None else None, maps)


def penetration_depth_mm(obj: ObjectGeometry, hand_vertices: np.ndarray) -> tuple[float, np.ndarray]:
    """PD: hand_vertices (T,V,3) metres (object frame) -> (mean mm, per frame (T,) mm)."""
    exact, _ = _signed_distances(obj, hand_vertices)
    per_frame = np.where(np.isnan(exact), 0.0, np.maximum(-exact, 0.0)).max(1) * 1e3
    return float(per_frame.mean()), per_frame


def intersection_volume_cm3(obj: ObjectGeometry, hand_vertices: np.ndarray, hand_faces: np.ndarray,
                            pitch: float = IV_PITCH) -> tuple[float, np.ndarray]:
    """IV: hand (T,V,3) metres (object frame), faces (F,3) -> (mean cm^3, per frame (T,) cm^3)."""
    res = hand_object_metrics(obj, hand_vertices, hand_faces, contacts=False, iv_pitch=pitch)
    return float(res.iv_cm3.mean()), res.iv_cm3


def contact_maps(obj: ObjectGeometry, hand_vertices: np.ndarray, hand_faces: np.ndarray,
                 threshold: float = CONTACT_THRESHOLD) -> np.ndarray:
    """Contact maps (T,N) bool on the object's N vertices; hand (T,V,3) metres, object frame."""
    return hand_object_metrics(obj, hand_vertices, hand_faces, contacts=True, iv_pitch=None,
                               threshold=threshold).contacts


def ground_truth_contacts(gt_vertices: np.ndarray, hand_faces: np.ndarray, obj: ObjectGeometry,
                          object_rotations: np.ndarray, object_translations: np.ndarray) -> np.ndarray:
    """Contact maps (T,N) bool of the ground-truth hand gt_vertices (T,V,3) metres, world
    frame, on the object at its poses (T,3,3), (T,3): what every prediction's C-IoU is against."""
    return contact_maps(obj, to_object_frame(gt_vertices, object_rotations, object_translations), hand_faces)


def evaluate_sequence(pred_vertices: np.ndarray, gt_vertices: np.ndarray, pred_joints: np.ndarray,
                      gt_joints: np.ndarray, hand_faces: np.ndarray, object_mesh: trimesh.Trimesh | ObjectGeometry,
                      object_rotations: np.ndarray, object_translations: np.ndarray,
                      iv_pitch: float = IV_PITCH, gt_contacts: np.ndarray | None = None) -> dict:
    """All four metrics of a predicted hand sequence against the ground truth.

    pred/gt_vertices (T,V,3), pred/gt_joints (T,21,3) metres, world frame; hand_faces
    (F,3); object_mesh in its own frame (or prepared); object_rotations (T,3,3) and
    object_translations (T,3): object vertices at frame t are ``R_t v + t_t``; iv_pitch (m);
    gt_contacts (T,N) bool: the ground truth's :func:`ground_truth_contacts`, when several
    predictions of one ground truth are scored (computed here when None).
    PD and IV are the prediction's. Returns ``mpjpe_mm`` (21 joints), ``mpjpe20_mm`` (the
    20 predicted: the wrist left out), ``pd_mm``, ``iv_cm3``, ``ciou_pct`` (floats; C-IoU
    over the ground-truth contact frames) and ``<metric>_per_frame`` arrays (T,) beside
    them, plus ``ciou_frames`` (int: how many ground-truth contact frames the C-IoU is
    over) and ``collides_per_frame`` (T,) bool.
    """
    obj = object_mesh if isinstance(object_mesh, ObjectGeometry) else ObjectGeometry.from_mesh(object_mesh)
    pred_local = to_object_frame(pred_vertices, object_rotations, object_translations)
    pred = hand_object_metrics(obj, pred_local, hand_faces, contacts=True, iv_pitch=iv_pitch)
    gt_maps = (ground_truth_contacts(gt_vertices, hand_faces, obj, object_rotations, object_translations)
               if gt_contacts is None else gt_contacts)
    if gt_maps.shape != pred.contacts.shape:
        raise ValueError(f"gt_contacts has shape {gt_maps.shape}, the prediction's maps {pred.contacts.shape}")
    mpjpe, mpjpe_frames = mpjpe_mm(pred_joints, gt_joints)
    mpjpe20, mpjpe20_frames = mpjpe20_mm(pred_joints, gt_joints)
    ciou, ciou_frames = contact_iou_pct(pred.contacts, gt_maps)
    return {"mpjpe_mm": mpjpe, "mpjpe20_mm": mpjpe20, "pd_mm": float(pred.pd_mm.mean()),
            "iv_cm3": float(pred.iv_cm3.mean()), "ciou_pct": ciou, "frames": int(len(pred_vertices)),
            "ciou_frames": int(gt_maps.any(1).sum()),
            "mpjpe_mm_per_frame": mpjpe_frames, "mpjpe20_mm_per_frame": mpjpe20_frames, "pd_mm_per_frame": pred.pd_mm,
            "iv_cm3_per_frame": pred.iv_cm3, "ciou_pct_per_frame": ciou_frames,
            "collides_per_frame": pred.collides}
