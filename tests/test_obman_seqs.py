"""obman_seqs: interpolation, palm normal, and one grasp through synthesis, filter, write, read."""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from pipeline.data.grab import read_grab_sequence
from pipeline.data.obman.meta_writer import write_obman_meta
from pipeline.data.records import StaticGrasp
from pipeline.data.synth.obman_seqs import ObmanSeqParams, _Context, _run_grasps, interpolate_sequence, palm_normal
from pipeline.geometry.rotations import axis_angle_to_matrix
from pipeline.hand.layer import HandModel


def test_interpolation_runs_from_source_to_target():
    rng = np.random.default_rng(0)
    o0, o1 = rng.normal(size=3) * 0.5, rng.normal(size=3) * 0.5
    p0, p1 = rng.normal(size=45) * 0.3, rng.normal(size=45) * 0.3
    a, b = np.zeros(3), np.array([0.0, 0.0, 0.3])
    seq = interpolate_sequence(o0, o1, p0, p1, a, b, 7)
    np.testing.assert_allclose(axis_angle_to_matrix(seq["global_orient"][[0, -1]]), axis_angle_to_matrix(np.stack([o0, o1])), atol=1e-9)
    np.testing.assert_allclose(axis_angle_to_matrix(seq["fullpose"][-1].reshape(15, 3)), axis_angle_to_matrix(p1.reshape(15, 3)), atol=1e-9)
    np.testing.assert_allclose(seq["transl"][:, 2], np.linspace(0, 0.3, 7), atol=1e-12)
    # SLERP: equal angular steps between consecutive global rotations
    r = axis_angle_to_matrix(seq["global_orient"])
    steps = [np.arccos(np.clip((np.trace(r[i].T @ r[i + 1]) - 1) / 2, -1, 1)) for i in range(6)]
    np.testing.assert_allclose(steps, steps[0], atol=1e-9)


def test_palm_normal_points_to_the_object(open_hand):
    model = HandModel(open_hand, dtype=torch.float64)
    with torch.no_grad():
        j = model(torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64)).joints[0].numpy()
    below = j[[0, 1, 4, 7, 10]].mean(0) - (0, 0.05, 0)
    n = palm_normal(j, below)
    assert n @ np.array([0, -1.0, 0]) > 0.9  # the open hand's palm faces -y at rest
    assert np.allclose(palm_normal(j, below + (0, 0.1, 0)), -n)


def test_one_grasp_round_trips_through_grab_files(open_hand, open_hand_path, tmp_path):
    model = HandModel(open_hand, dtype=torch.float64)
    pose = open_hand.hands_mean * 0.5
    with torch.no_grad():
        out = model(torch.zeros(1, 3, dtype=torch.float64), torch.as_tensor(pose)[None])
    v, j = out.vertices[0].numpy(), out.joints[0].numpy()
    sphere = trimesh.creation.icosphere(3, 0.03)
    lowest = v[np.argsort(v[:, 1])[:30]].mean(0)
    transl = -lowest + (0.0, 0.031, 0.0)  # palm resting on the sphere top
    mesh_path = tmp_path / "objects" / "ball.ply"
    mesh_path.parent.mkdir()
    sphere.export(mesh_path)
    grasp = StaticGrasp("ball", mesh_path, "right", np.zeros(3), pose, np.zeros(10), transl, v + transl, j + transl)
    meta = tmp_path / "grasps" / "train" / "meta" / "00000000.pkl"
    write_obman_meta(meta, grasp, 1.0, np.random.default_rng(0), "train", hand_components=open_hand.hands_components)
    params = ObmanSeqParams(frames=12, iv_threshold_cm3=1000.0, workers=1)
    ctx = _Context(open_hand, tmp_path / "out", params, 0.003, str(open_hand_path))
    rows = _run_grasps(ctx, [(0, str(meta))])
    assert rows[0]["written"] and rows[0]["frames"] == 12
    rec = read_grab_sequence(ctx.out_root / rows[0]["path"], "right")
    assert rec.fps == 30.0 and rec.num_frames == 12 and rec.synthetic
    np.testing.assert_allclose(rec.object_rotation, np.broadcast_to(np.eye(3), (12, 3, 3)), atol=1e-6)
    # the last frame is the grasp: the rebuilt hand sits where the grasp's hand was
    tm = model  # zero betas: the template file is the model's own template
    with torch.no_grad():
        last = tm(torch.as_tensor(rec.global_orient[-1:]), torch.as_tensor(rec.hand_pose[-1:]),
                  transl=torch.as_tensor(rec.transl[-1:])).vertices[0].numpy()
    np.testing.assert_allclose(last, v + transl, atol=2e-5)  # float32 storage
    np.testing.assert_allclose(rec.hand_template, v * 0 + model.v_template.numpy(), atol=1e-6)
    # the start lies 12 frames x 3 mm back along the palm normal (away from the ball)
    travel = np.linalg.norm(rec.transl[0] - rec.transl[-1])
    assert abs(travel - 0.036) < 1e-5 and rec.transl[0][1] > rec.transl[-1][1]
    assert rec.contact is not None and (rec.contact[-1] > 0).any()
    # a threshold below the grasp's own overlap drops it
    strict = _Context(open_hand, tmp_path / "out2", ObmanSeqParams(frames=12, iv_threshold_cm3=-1.0, workers=1),
                      0.003, str(open_hand_path))
    dropped = _run_grasps(strict, [(0, str(meta))])
    assert not dropped[0]["written"] and not (strict.out_root / dropped[0]["path"]).exists()
