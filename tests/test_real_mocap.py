"""Real captures as a data source (pipeline/data/myodm, model/contact_repair.py, model/real_takes.py,
stages/real_mocap.py): the takes' reader refuses bad files naming them, the MyoHand's kinematics
match MuJoCo's and the MANO correspondence holds on the shipped model, the contact repair pulls a
hand out of an object and keeps its touching pad on the surface, and a converted take reads back
through the GRAB reader and the frames code as the fitted hand it was written from."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from model.contact_repair import RepairParams, finger_pads, repair_contact
from model.fit_mano import FitWeights, ObjectTrack, fit_mano
from model.fit_mano import template_betas
from model.real_takes import RealMocapParams, TakeInput, convert_take, mesh_centre, resample_take
from pipeline.data.frames import FrameParams, canonical_segments
from pipeline.data.grab import read_grab_sequence
from pipeline.data.mesh_file import read_mesh
from pipeline.data.myodm.grab_format import contact_ids
from pipeline.data.myodm.kinematics import (MANO_BODIES, MyoHandModelError, check_correspondence, load_myohand,
                                            myohand_joints, object_body_offset, object_pose)
from pipeline.data.myodm.takes import list_take_files, myodm_data_dir, myohand_model_xml, read_take, take_name
from pipeline.data.objects import ObjectMesh, myosuite_object_dir, prepare_object
from pipeline.data.records import DataFormatError
from pipeline.evaluation.metrics import ObjectGeometry, penetration_depth_mm
from pipeline.geometry.object_field import ObjectField
from pipeline.hand.kinematic_tree import FINGER_CHAINS, PARENTS_21
from pipeline.hand.layer import HandModel

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def myohand():
    return load_myohand(myohand_model_xml().parent)


def _write_take(path, **arrays):
    good = {"time": np.arange(5) * 0.02, "robot": np.zeros((5, 29)),
            "object": np.tile([0.0, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0], (5, 1))}
    good.update(arrays)
    np.savez(path, **{k: v for k, v in good.items() if v is not None})
    return path


# ---- the takes ----------------------------------------------------------------------------------

def test_the_installed_takes_are_95_right_hand_takes_at_50_hz_named_by_object_and_action():
    files = list_take_files(myodm_data_dir())
    assert len(files) == 95
    take = read_take(myodm_data_dir() / "MyoHand_mug_drink3.npz")
    assert (take.name, take.object_name, take.action) == ("mug_drink3", "mug", "drink3")
    assert take.robot.shape == (take.num_frames, 29) and take.fps == pytest.approx(50.0)
    np.testing.assert_allclose(np.linalg.norm(take.object_quaternion, axis=1), 1.0, atol=1e-12)
    assert take_name("MyoHand_cup_pour1.npz") == ("cup_pour1", "cup", "pour1")


@pytest.mark.parametrize("arrays, problem", [
    ({"robot": None}, "missing key 'robot'"),
    ({"robot": np.zeros((5, 28))}, "'robot' has shape (5, 28), expected (T, 29)"),
    ({"robot": np.full((5, 29), np.nan)}, "'robot' contains NaN"),
    ({"time": np.arange(4) * 0.02}, "time, robot and object have 4, 5 and 5 frames"),
    ({"time": np.zeros(5)}, "'time' is not strictly increasing"),
    ({"object": np.tile([0, 0, 0.1, 2.0, 0, 0, 0], (5, 1))}, "quaternions are not unit"),
])
def test_a_bad_take_is_a_data_format_error_naming_the_file_and_the_problem(tmp_path, arrays, problem):
    path = _write_take(tmp_path / "MyoHand_cup_pour1.npz", **arrays)
    with pytest.raises(DataFormatError) as err:
        read_take(path)
    assert str(path) in str(err.value) and problem in str(err.value)


def test_a_corrupt_or_pickled_take_is_refused_naming_the_file(tmp_path):
    corrupt = tmp_path / "MyoHand_cup_pour1.npz"
    corrupt.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(DataFormatError, match="unreadable take"):
        read_take(corrupt)
    pickled = tmp_path / "MyoHand_cup_lift.npz"
    _write_take(pickled, robot=np.array([{"x": 1}] * 5, dtype=object))
    with pytest.raises(DataFormatError, match=str(pickled)):
        read_take(pickled)
    with pytest.raises(DataFormatError, match="not a take name"):
        read_take(tmp_path / "cup.npz")


# ---- kinematics ---------------------------------------------------------------------------------

def test_the_correspondence_holds_on_the_shipped_model(myohand):
    check_correspondence(myohand)   # load_myohand checked it too; the names, origins and chains
    # every hinge of the 16 bodies is at its body's origin, so the body origin is the joint centre
    ids = [myohand.body(b).id for b in MANO_BODIES]
    hinges = [j for j in range(myohand.njnt) if myohand.jnt_bodyid[j] in ids]
    assert len(hinges) == 22 and np.abs(myohand.jnt_pos[hinges]).max() == 0.0


def test_a_model_without_the_hand_is_refused_naming_it():
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body name='lunate'><joint type='hinge'/>"
                                           "<geom size='0.01'/></body></worldbody></mujoco>")
    with pytest.raises(MyoHandModelError, match="toy.xml: no body or site proxph2"):
        check_correspondence(model, "toy.xml")


def test_fk_joints_keep_every_bone_length_and_follow_the_chains(myohand):
    take = read_take(myodm_data_dir() / "MyoHand_apple_pass1.npz")
    joints = myohand_joints(myohand, take.robot)
    assert joints.shape == (take.num_frames, 21, 3)
    # rigid phalanges: each joint's distance to its parent is the same in every frame
    for k, parent in enumerate(PARENTS_21):
        if parent >= 0 and parent != 0:
            bone = np.linalg.norm(joints[:, k] - joints[:, parent], axis=-1)
            assert np.ptp(bone) < 1e-9, (k, parent)
    # a hand's proportions: finger bones 1-6 cm, tips beyond the distal joints
    for chain in FINGER_CHAINS.values():
        lengths = np.linalg.norm(np.diff(joints[0, list(chain)], axis=0), axis=-1)
        assert (lengths > 0.008).all() and (lengths < 0.06).all()


def test_object_pose_is_what_mujoco_makes_of_the_slides_and_hinges():
    """myohand_object.xml's object body: pos + three slides + hinges x, y, z, fed the take's
    position and the quaternion's intrinsic xyz Euler angles (myosuite's quat2euler)."""
    offset = object_body_offset(myohand_model_xml())
    np.testing.assert_allclose(offset, [0.0, 0.0, 0.035])
    xml = (f"<mujoco><worldbody><body name='o' pos='{offset[0]} {offset[1]} {offset[2]}'>"
           + "".join(f"<joint type='slide' axis='{a}'/>" for a in ("1 0 0", "0 1 0", "0 0 1"))
           + "".join(f"<joint type='hinge' axis='{a}'/>" for a in ("1 0 0", "0 1 0", "0 0 1"))
           + "<geom size='0.01'/></body></worldbody></mujoco>")
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    take = read_take(myodm_data_dir() / "MyoHand_mug_drink3.npz")
    rot, trans = object_pose(take.object_position, take.object_quaternion, offset)
    for t in (0, take.num_frames // 2, take.num_frames - 1):
        q = take.object_quaternion[t]
        data.qpos[:3] = take.object_position[t]
        data.qpos[3:] = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_euler("XYZ")
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(trans[t], data.xpos[1], atol=1e-12)
        np.testing.assert_allclose(rot[t], data.xmat[1].reshape(3, 3), atol=1e-9)


def test_the_library_mesh_centre_and_a_wrong_size_refused():
    stl = read_mesh(myosuite_object_dir() / "apple" / "apple.stl", process=True)
    centred, _ = prepare_object(ObjectMesh("apple", "grab-myosuite", stl))
    c = mesh_centre(stl.bounds, centred.mesh.bounds, 1e-6, "apple.ply")
    np.testing.assert_allclose(centred.mesh.vertices + c, stl.vertices, atol=1e-12)
    with pytest.raises(DataFormatError, match="big.ply: the library's mesh has extents"):
        mesh_centre(stl.bounds, 2 * centred.mesh.bounds, 1e-6, "big.ply")


# ---- the repair ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def hand(open_hand):
    return HandModel(open_hand, dtype=torch.float64)


def _pressed_hand(hand, frames=4):
    """A slightly curled hand and a box whose top face cuts 6 mm into its lowest part."""
    pose = torch.zeros(frames, 45, dtype=torch.float64)
    pose[:, 2::3] = 0.2
    out = hand(torch.zeros(frames, 3, dtype=torch.float64), pose)
    lowest = float(out.vertices[0, :, 2].min())
    box = trimesh.creation.box(extents=(0.3, 0.3, 0.1))
    box.apply_translation((0.0, 0.0, lowest + 0.006 - 0.05))
    eye = np.broadcast_to(np.eye(3), (frames, 3, 3)).copy()
    track = ObjectTrack.from_mesh(box, eye, np.zeros((frames, 3)))
    return out, box, track, pose


def test_the_repair_pulls_the_hand_out_and_keeps_the_pad_on_the_surface(hand):
    out, box, track, _ = _pressed_hand(hand)
    fit = fit_mano(hand, out.joints, FitWeights(betas=1000.0), iterations=5)
    geometry = ObjectGeometry.from_mesh(box)
    before, _ = penetration_depth_mm(geometry, fit.vertices.numpy())
    assert 4.0 < before < 8.0
    result = repair_contact(hand, fit, out.joints, track, FitWeights(betas=1000.0), RepairParams())
    after, _ = penetration_depth_mm(geometry, result.fit.vertices.numpy())
    assert after < 0.25 * before
    touching = np.nonzero(result.contacts.all(0))[0]        # the pads within 5 mm or inside in every frame
    assert len(touching) >= 1
    field = ObjectField(box)
    for k in touching:                                      # ... stay on the surface, within 2 mm
        d = field.signed_distance(result.fit.vertices[:, finger_pads(hand)[k]].reshape(-1, 3).numpy())
        assert np.abs(d.reshape(4, -1).min(1)).max() < 0.002, k
    assert result.fit.joint_error_mm < 8.0                  # the joints moved a few millimetres, not centimetres


def test_a_hand_far_from_the_object_is_left_as_fitted(hand):
    out, box, _, _ = _pressed_hand(hand)
    far = ObjectTrack.from_mesh(box, np.broadcast_to(np.eye(3), (4, 3, 3)).copy(), np.tile([0.0, 0.0, -0.5], (4, 1)))
    fit = fit_mano(hand, out.joints, FitWeights(betas=1000.0), iterations=2)
    result = repair_contact(hand, fit, out.joints, far, FitWeights(betas=1000.0), RepairParams())
    assert result.fit is fit and not result.contacts.any()


def test_contact_ids_mark_the_object_vertices_near_the_hand_with_the_right_hands_part_ids():
    obj = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    hand_v = np.array([[[0.001, 0.0, 0.0], [0.5, 0.5, 0.5]], [[0.3, 0.0, 0.0], [0.1, 0.002, 0.0]]])
    ids = contact_ids(obj, hand_v, np.array([3, 0]), 0.003)
    assert ids.tolist() == [[43, 0], [0, 22]]               # index3 -> GRAB's right index3 (43); wrist -> 22


# ---- a converted take reads back as written ----------------------------------------------------------

@pytest.fixture(scope="module")
def converted(tmp_path_factory, hand, myohand):
    """mug_lift's first 20 frames (50 Hz) converted into a GRAB tree, with the library mesh."""
    root = tmp_path_factory.mktemp("real")
    stl = read_mesh(myosuite_object_dir() / "mug" / "mug.stl", process=True)
    centred, _ = prepare_object(ObjectMesh("mug", "grab-myosuite", stl))
    mesh_file = root / "mug.ply"
    mesh_file.write_bytes(trimesh.exchange.ply.export_ply(centred.mesh, encoding="binary"))
    take = read_take(myodm_data_dir() / "MyoHand_mug_lift.npz")
    take = type(take)(take.name, take.object_name, take.action, take.path, take.time[:20], take.robot[:20],
                      take.object_position[:20], take.object_quaternion[:20])
    job = TakeInput(take, myohand_joints(myohand, take.robot), object_body_offset(myohand_model_xml()), mesh_file,
                    mesh_centre(stl.bounds, read_mesh(mesh_file).bounds, 1e-6, "mug.ply"))
    p = RealMocapParams(fit_iterations=3, repair_steps=2, workers=1)
    row = convert_take(hand, job, root / "out", p)
    return root, job, row, stl


def test_the_grab_file_rebuilds_the_repaired_hand_and_the_objects_pose(converted, open_hand):
    root, job, row, stl = converted
    record = read_grab_sequence(root / "out" / "grab" / "s_myo" / "mug_lift.npz", "right")
    assert record.fps == 30.0 and record.num_frames == row["frames"] == 12 and record.object_name == "mug"
    from pipeline.hand.layer import model_with_template
    model = model_with_template(open_hand, record.hand_template, side="right")
    with torch.no_grad():
        joints = model(*(torch.as_tensor(x) for x in (record.global_orient, record.hand_pose)), None,
                       torch.as_tensor(record.transl)).joints.numpy()
    # the joints the file rebuilds are the repaired fit's: their error to the captured joints is the manifest's
    rot, trans = object_pose(job.take.object_position, job.take.object_quaternion, job.body_offset)
    target, _, _ = resample_take(job.joints, rot, trans, 50.0, 30.0)
    assert np.linalg.norm(joints - target, axis=-1).mean() * 1000 == pytest.approx(row["residual_repaired_mm"], abs=2e-3)
    # the library mesh at the file's pose is myosuite's STL at the take's pose (frame 0 is an input frame)
    mesh = read_mesh(record.object_mesh)
    world = mesh.vertices @ record.object_rotation[0].T + record.object_translation[0]
    np.testing.assert_allclose(world, stl.vertices @ rot[0].T + trans[0], atol=1e-6)
    # one shape for the take, in the model's shape space: the template's betas are the MyoHand's proportions
    betas = template_betas(HandModel(open_hand, dtype=torch.float64), record.hand_template)
    np.testing.assert_allclose(betas[:3], [row["beta0"], row["beta1"], row["beta2"]], atol=2e-3)
    assert record.contact.shape == (12, len(mesh.vertices)) and (record.contact > 0).any()


def test_the_frames_code_reads_the_converted_take_as_a_segment(converted, open_hand):
    root, _, row, _ = converted
    record = read_grab_sequence(root / "out" / "grab" / "s_myo" / "mug_lift.npz", "right")
    field = ObjectField(read_mesh(record.object_mesh))
    segments = canonical_segments(record, open_hand, field, FrameParams(min_frames=5))
    assert len(segments) == 1 and segments[0].split == "test" and segments[0].object_name == "mug"


def test_the_repair_reduced_the_penetration_and_reports_both(converted):
    _, _, row, _ = converted
    assert row["pd_repaired_mm"] < 0.9 * row["pd_fit_mm"]   # the mean depth; a single deepest vertex may stay
    assert row["residual_fit_mm"] < row["residual_repaired_mm"] < 15.0
    assert 0 <= row["contacts_kept"] <= row["finger_contacts"]


def test_a_given_shape_is_held_and_the_pose_recovered(hand):
    betas = torch.tensor([-0.85, -1.4, 0.2, 0, 0, 0, 0, 0, 0, 0], dtype=torch.float64)
    pose = torch.zeros(3, 45, dtype=torch.float64)
    pose[:, 2::3] = torch.tensor([0.1, 0.3, 0.5], dtype=torch.float64)[:, None]
    orient = torch.tensor([[0.2, -0.1, 0.3]] * 3, dtype=torch.float64)
    transl = torch.tensor([[0.01, 0.02, 0.03]] * 3, dtype=torch.float64)
    target = hand(orient, pose, betas.expand(3, -1), transl).joints
    fit = fit_mano(hand, target, FitWeights(), iterations=5, betas=betas)
    assert torch.equal(fit.betas, betas) and fit.joint_error_mm < 0.05
    free = fit_mano(hand, target, FitWeights(betas=1e6), iterations=5)   # a stiff shape prior: not that hand
    assert free.joint_error_mm > 10 * fit.joint_error_mm
