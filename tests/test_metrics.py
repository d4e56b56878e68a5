"""The four metrics on exact cases, and IV against manifold3d's exact boolean volume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from pipeline.evaluation.metrics import (ObjectGeometry, contact_iou_pct, contact_maps, evaluate_sequence,
                                         ground_truth_contacts,
                                         hand_object_metrics, intersection_volume_cm3, mpjpe20_mm, mpjpe_mm,
                                         penetration_depth_mm)
from pipeline.evaluation.seal import boundary_edges, seal_hand
from pipeline.hand.layer import HandModel


def _shifted(mesh: trimesh.Trimesh, offsets) -> np.ndarray:
    """(T,V,3) copies of the mesh's vertices moved by each offset (3,)."""
    return np.stack([mesh.vertices + np.asarray(o, float) for o in offsets])


# --- sealing ---------------------------------------------------------------------------------

def _open_cylinder(ends: int) -> trimesh.Trimesh:
    """A cylinder (r 2 cm, h 5 cm) with its top cap (ends=1) or both caps (ends=2) removed."""
    cyl = trimesh.creation.cylinder(0.02, 0.05, sections=48)
    centre_z = cyl.vertices[cyl.faces].mean(1)[:, 2]
    normal_z = cyl.face_normals[:, 2]
    drop = normal_z > 0.99 if ends == 1 else np.abs(normal_z) > 0.99
    mesh = trimesh.Trimesh(cyl.vertices, cyl.faces[~drop], process=False)
    assert not mesh.is_watertight and np.all(np.abs(centre_z[drop]) > 0.02)
    return mesh


@pytest.mark.parametrize("ends", [1, 2])
def test_seal_hand_closes_an_open_cylinder(ends):
    mesh = _open_cylinder(ends)
    assert len(boundary_edges(mesh.faces)) == 48 * ends
    v, f = seal_hand(mesh.vertices, mesh.faces)
    sealed = trimesh.Trimesh(v, f, process=False)
    sealed.merge_vertices()  # the original cylinder's cap centres are unused vertices
    assert sealed.is_watertight and sealed.is_winding_consistent
    assert len(v) == len(mesh.vertices) + ends  # one centroid per hole
    closed = trimesh.creation.cylinder(0.02, 0.05, sections=48)
    assert sealed.volume == pytest.approx(closed.volume, rel=1e-9)  # planar holes: the fan is the cap
    np.testing.assert_array_equal(v[: len(mesh.vertices)], mesh.vertices)


def test_seal_hand_is_batched_and_leaves_closed_meshes_alone():
    mesh = _open_cylinder(1)
    frames = _shifted(mesh, [(0, 0, 0), (0.1, 0.0, 0.0)])
    v, f = seal_hand(frames, mesh.faces)
    assert v.shape == (2, len(mesh.vertices) + 1, 3)
    np.testing.assert_allclose(v[1, -1] - v[0, -1], (0.1, 0.0, 0.0), atol=1e-12)
    box = trimesh.creation.box((0.01, 0.02, 0.03))
    v2, f2 = seal_hand(box.vertices, box.faces)
    assert v2 is box.vertices or np.array_equal(v2, box.vertices)
    np.testing.assert_array_equal(f2, box.faces)


# --- MPJPE and C-IoU --------------------------------------------------------------------------

def test_mpjpe_of_a_known_offset():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(4, 21, 3)) * 0.05
    offsets = np.array([[0.003, 0.004, 0.0], [0.0, 0.0, 0.01], [0.0, 0.0, 0.0], [-0.006, 0.0, 0.008]])
    mean, per_frame = mpjpe_mm(gt + offsets[:, None], gt)
    np.testing.assert_allclose(per_frame, [5.0, 10.0, 0.0, 10.0], atol=1e-9)
    assert mean == pytest.approx(6.25)


def test_contact_iou_counts_only_frames_with_contact():
    pred = np.array([[1, 1, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0]], bool)
    gt = np.array([[1, 0, 1, 0], [0, 0, 0, 0], [1, 0, 0, 0]], bool)
    mean, per_frame = contact_iou_pct(pred, gt)
    assert per_frame[0] == pytest.approx(100 / 3) and np.isnan(per_frame[1]) and per_frame[2] == 100.0
    assert mean == pytest.approx((100 / 3 + 100) / 2)
    assert np.isnan(contact_iou_pct(pred[1:2], gt[1:2])[0])


def test_contact_iou_is_over_the_ground_truth_contact_frames_for_every_prediction():
    """A prediction touching the object in a frame where the ground truth does not adds no
    frame to the mean: two predictions of the same ground truth are scored over the same
    frames (frames 0 and 2 here), whatever they touch."""
    gt = np.array([[1, 0, 1, 0], [0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]], bool)
    quiet = np.array([[1, 1, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]], bool)
    eager = quiet.copy()
    eager[1] = eager[3] = [0, 1, 1, 1]                 # contact where the ground truth has none
    misses = np.zeros_like(gt)                         # no contact anywhere: IoU 0 where gt touches
    scored = {name: contact_iou_pct(pred, gt) for name, pred in
              (("quiet", quiet), ("eager", eager), ("misses", misses))}
    for name, (mean, per_frame) in scored.items():
        np.testing.assert_array_equal(np.isfinite(per_frame), [True, False, True, False], err_msg=name)
    assert scored["quiet"][0] == scored["eager"][0] == pytest.approx((100 / 3 + 100) / 2)
    assert scored["misses"][0] == 0.0
    mean, per_frame = contact_iou_pct(eager, np.zeros_like(gt))   # no ground-truth contact: undefined
    assert np.isnan(mean) and np.isnan(per_frame).all()


def test_mpjpe20_leaves_out_the_wrist():
    """Only the wrist (an input of the method) wrong: 0 over the 20 predicted joints, and a
    21st of the wrist's error over all 21."""
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(3, 21, 3)) * 0.05
    pred = gt.copy()
    pred[:, 0] += [0.0, 0.021, 0.0]                    # 21 mm off at the wrist only
    mean20, per20 = mpjpe20_mm(pred, gt)
    assert mean20 == 0.0 and (per20 == 0.0).all()
    mean21, per21 = mpjpe_mm(pred, gt)
    np.testing.assert_allclose(per21, 1.0, atol=1e-9)
    pred[:, 5] += [0.004, 0.0, 0.003]                  # and 5 mm at one finger joint
    assert mpjpe20_mm(pred, gt)[0] == pytest.approx(5.0 / 20)


# --- PD: a sphere pushed into a box -----------------------------------------------------------

def test_penetration_depth_of_a_sphere_pushed_into_a_box():
    box = ObjectGeometry.from_mesh(trimesh.creation.box((0.1, 0.1, 0.1)))  # top face z = 0.05
    sphere = trimesh.creation.uv_sphere(0.02, count=[32, 32])  # pole vertex at z = -0.02
    depths = np.array([0.0, 0.001, 0.004, 0.0075])
    frames = _shifted(sphere, [(0.003, -0.002, 0.05 + 0.02 - d) for d in depths] + [(0, 0, 0.2)])
    mean, per_frame = penetration_depth_mm(box, frames)
    # the flat face's signed distance is exact (float32 queries): the pole is the deepest vertex
    np.testing.assert_allclose(per_frame, np.r_[depths, 0.0] * 1e3, atol=1e-4)
    assert mean == pytest.approx(np.r_[depths, 0.0].mean() * 1e3, abs=1e-4)
    res = hand_object_metrics(box, frames, sphere.faces)
    np.testing.assert_allclose(res.pd_mm, per_frame)
    assert not res.collides[-1] and res.iv_cm3[-1] == 0.0 and not res.contacts[-1].any()


# --- IV: analytic overlaps --------------------------------------------------------------------

def _lens_volume(r1: float, r2: float, d: float) -> float:
    """Volume of the intersection of two balls of radii r1, r2 with centres d apart."""
    return math.pi * (r1 + r2 - d) ** 2 * (d * d + 2 * d * r2 - 3 * r2 * r2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1 * r1) / (12 * d)


def _faceting(mesh: trimesh.Trimesh, radius: float) -> float:
    """Relative volume deficit of a sphere mesh against the true ball (it is inscribed)."""
    return 1 - mesh.volume / (4 / 3 * math.pi * radius**3)


PITCH = 0.0005


def test_iv_of_two_spheres_matches_the_lens_volume():
    big, small = trimesh.creation.icosphere(5, 0.03), trimesh.creation.icosphere(5, 0.02)
    obj = ObjectGeometry.from_mesh(big)
    d = 0.035
    mean, per_frame = intersection_volume_cm3(obj, _shifted(small, [(d, 0, 0), (0.06, 0, 0)]), small.faces, pitch=PITCH)
    exact = _lens_volume(0.03, 0.02, d) * 1e6
    assert exact > 1.0
    # the meshes are inscribed in the balls (faceting deficit ~0.1 %); the lattice count at
    # 0.5 mm on a ~9 cm^2 boundary errs by far less than one boundary layer (A h = 4.5 cm^3)
    # because straddling cells fall in and out evenly: 0.5 % covers both
    tol = 0.005 + _faceting(big, 0.03) + _faceting(small, 0.02)
    assert per_frame[0] == pytest.approx(exact, rel=tol)
    assert per_frame[1] == 0.0 and mean == pytest.approx(per_frame[0] / 2)


def test_iv_of_a_sphere_in_a_box_matches_the_cap_volume():
    box = ObjectGeometry.from_mesh(trimesh.creation.box((0.1, 0.1, 0.1)))
    sphere = trimesh.creation.icosphere(5, 0.02)
    a = 0.008  # sphere centre this far above the top face
    _, per_frame = intersection_volume_cm3(box, _shifted(sphere, [(0.001, 0.002, 0.05 + a)]), sphere.faces, pitch=PITCH)
    h = 0.02 - a
    exact = math.pi * h * h * (3 * 0.02 - h) / 3 * 1e6
    assert exact > 1.0
    assert per_frame[0] == pytest.approx(exact, rel=0.005 + 2 * _faceting(sphere, 0.02))


def test_containment_counts_as_collision():
    """A small sphere wholly inside a big one: no crossing triangles, yet IV = its volume."""
    big, small = trimesh.creation.icosphere(4, 0.03), trimesh.creation.icosphere(4, 0.01)
    _, iv = intersection_volume_cm3(ObjectGeometry.from_mesh(big), small.vertices[None], small.faces, pitch=PITCH)
    assert iv[0] == pytest.approx(small.volume * 1e6, rel=0.02)
    # and the other way round: the "hand" contains the object
    res = hand_object_metrics(ObjectGeometry.from_mesh(small), big.vertices[None], big.faces, iv_pitch=PITCH)
    assert res.collides[0] and res.iv_cm3[0] == pytest.approx(small.volume * 1e6, rel=0.02)
    assert res.contacts[0].all()  # every object vertex lies inside the hand


# --- hands --------------------------------------------------------------------------------------

def _posed(open_hand, pose_scale: float = 0.0, seed: int = 0):
    model = HandModel(open_hand, dtype=torch.float64)
    rng = np.random.default_rng(seed)
    pose = torch.as_tensor(open_hand.hands_mean * pose_scale + rng.normal(0, 0.02, 45) * (pose_scale > 0))[None]
    with torch.no_grad():
        out = model(torch.zeros(1, 3, dtype=torch.float64), pose)
    return out.vertices[0].numpy(), out.joints[0].numpy(), model.faces.numpy()


def _palm_box(hand_v: np.ndarray, push: float) -> trimesh.Trimesh:
    """A 4 cm box centred under the hand's palm (palm faces -y for the open hand at rest)
    with its top face ``push`` metres above the lowest palm vertex."""
    centre = np.median(hand_v, 0)
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    over = np.all(np.abs(hand_v[:, [0, 2]] - centre[[0, 2]]) < 0.02, axis=1)
    lowest = hand_v[over, 1].min()
    box.apply_translation((centre[0], lowest + push - 0.02, centre[2]))
    return box


def test_identical_hands_have_full_contact_iou(open_hand):
    v, j, f = _posed(open_hand)
    box = _palm_box(v, 0.001)
    eye = np.eye(3)[None]
    res = evaluate_sequence(v[None], v[None], j[None], j[None], f, box, eye, np.zeros((1, 3)))
    assert res["ciou_pct"] == 100.0 and res["mpjpe_mm"] == 0.0
    # the palm rests 1 mm deep in the box top: PD against trimesh's signed distance (+ inside)
    depth = max(trimesh.proximity.signed_distance(box, v).max(), 0.0) * 1e3
    assert 0.3 < depth <= 1.0 + 1e-6 and res["pd_mm"] == pytest.approx(depth, abs=1e-4)


def test_given_ground_truth_contacts_score_like_computed_ones(open_hand):
    # the ground truth's maps computed once and passed in (evaluate: one per segment, every
    # variant against it) give the same scores as computing them per call
    v, j, f = _posed(open_hand)
    obj = ObjectGeometry.from_mesh(_palm_box(v, 0.001))
    gt = np.stack([v, v + [0.0, 0.002, 0.0]])
    pred = np.stack([v + [0.0, 0.001, 0.0], v])
    rot, transl = np.stack([np.eye(3)] * 2), np.zeros((2, 3))
    maps = ground_truth_contacts(gt, f, obj, rot, transl)
    assert maps.shape == (2, len(obj.vertices)) and maps[0].any()
    a = evaluate_sequence(pred, gt, np.stack([j, j]), np.stack([j, j]), f, obj, rot, transl)
    b = evaluate_sequence(pred, gt, np.stack([j, j]), np.stack([j, j]), f, obj, rot, transl, gt_contacts=maps)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    with pytest.raises(ValueError, match="gt_contacts"):
        evaluate_sequence(pred, gt, np.stack([j, j]), np.stack([j, j]), f, obj, rot, transl, gt_contacts=maps[:1])


def test_a_hand_away_from_the_object_scores_zero(open_hand):
    v, _, f = _posed(open_hand)
    box = _palm_box(v, -0.01)  # 1 cm below the palm
    res = hand_object_metrics(ObjectGeometry.from_mesh(box), v[None], f)
    assert res.pd_mm[0] == 0.0 and res.iv_cm3[0] == 0.0 and not res.collides[0] and not res.contacts[0].any()


def test_contact_map_is_the_vertices_within_2mm(open_hand):
    v, _, f = _posed(open_hand)
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    for _ in range(4):
        box = box.subdivide()  # vertices 2.5 mm apart
    top = _palm_box(v, 0.0)
    box.apply_translation(top.bounds.mean(0))
    obj = ObjectGeometry.from_mesh(box)
    found = []
    for shift in (0.004, 0.001, -0.001, -0.003):  # into the box top (+) or above it (-)
        hand = v + (0, -shift, 0)
        maps = contact_maps(obj, hand[None], f)[0]
        # reference: trimesh's exact closest points on the hand, and its inside test
        hand_mesh = trimesh.Trimesh(hand, f, process=False)
        _, dist, _ = trimesh.proximity.closest_point(hand_mesh, box.vertices)
        inside = hand_mesh.contains(box.vertices)
        expected = (dist <= 0.002) | inside
        np.testing.assert_array_equal(maps, expected)
        found.append((int(inside.sum()), int(expected.sum())))
    assert found[0][0] > 0 and found[2][1] > 0 and found[2][0] == 0 and found[3][1] == 0, found


# --- IV against manifold3d ---------------------------------------------------------------------

def _manifold_volume(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    import manifold3d

    def solid(m):
        return manifold3d.Manifold(manifold3d.Mesh(vert_properties=np.asarray(m.vertices, np.float32),
                                                   tri_verts=np.asarray(m.faces, np.uint32)))
    return (solid(a) ^ solid(b)).volume()


def _hand_object_pairs(open_hand):
    v, _, f = _posed(open_hand)
    vc, _, fc = _posed(open_hand, pose_scale=0.6, seed=3)
    centre, centre_c = np.median(v, 0), np.median(vc, 0)
    sphere = trimesh.creation.icosphere(4, 0.03)
    sphere.apply_translation(centre + (0.0, -0.035, 0.0))
    cyl = trimesh.creation.cylinder(0.02, 0.12, sections=64)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    cyl.apply_translation(centre_c + (0.0, -0.022, 0.0))
    box = _palm_box(v, 0.008)
    # flat faces parallel to the lattice (the palm, the box) bias the count by up to one layer
    # of cells over their whole area, a systematic error: tilt each scene off the lattice axes
    pairs = []
    for name, hand, faces, mesh, angle in (("box", v, f, box, 0.35), ("sphere", v, f, sphere, 0.5),
                                           ("cylinder", vc, fc, cyl, 0.25)):
        tilt = trimesh.transformations.rotation_matrix(angle, (1.0, 0.6, 0.3), np.median(hand, 0))
        mesh.apply_transform(tilt)
        pairs.append((name, trimesh.transform_points(hand, tilt), faces, mesh))
    return pairs


def test_iv_converges_to_manifold3d_for_hand_object_pairs(open_hand):
    report = {}
    for name, v, f, obj_mesh in _hand_object_pairs(open_hand):
        exact = _manifold_volume(trimesh.Trimesh(v, f, process=False), obj_mesh) * 1e6
        assert exact >= 1.0, f"{name}: overlap {exact:.2f} cm^3 is too small for the check"
        obj = ObjectGeometry.from_mesh(obj_mesh)
        errors = {}
        for pitch in (0.005, 0.002, 0.001):
            iv = intersection_volume_cm3(obj, v[None], f, pitch=pitch)[1][0]
            errors[pitch] = abs(iv - exact) / exact
        report[name] = (exact, errors)
        assert errors[0.001] <= 0.05, f"{name}: {errors}"
        assert errors[0.001] <= errors[0.005] + 0.01, f"{name}: {errors}"
    print("\nIV vs manifold3d (relative error by pitch):")
    for name, (exact, errors) in report.items():
        print(f"  {name}: exact {exact:.3f} cm^3, " + ", ".join(f"{p * 1e3:g} mm {e * 100:.2f} %" for p, e in errors.items()))
