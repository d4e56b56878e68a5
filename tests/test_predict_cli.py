"""`gears predict` end to end with saved known-output models and a primitive mesh: the sensor
settings fed are the model files' own, a params file or --hand that disagrees with them is
refused, and bad inputs give one-line errors (exit 2)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from gears.cli import main
from model.disp_net import JointDisplacementNet
from model.init_net import JointInitNet
from model.model_io import save_model
from pipeline.geometry.rotations import matrix_to_axis_angle
from pipeline.hand.layer import HandModel
from pipeline.hand.model_file import write_hand_model
from tests.oracle_models import oracle_init_net, oracle_inputs, zero_disp_net
from tests.test_inference import known_hand

# what the saved models record: on purpose none of the params.yaml / dataclass defaults, so a
# setting fed from anywhere but the model files shows
CUBE_POINTS, SPHERE_K = 96, 40
# the fit the known answers assume (see tests.test_inference.KNOWN_FIT)
KNOWN_FIT = "fit_mano:\n  betas: 0.01\n  penetration: 0.0\n"


@pytest.fixture()
def inputs(tmp_path, open_hand, open_hand_path):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    traj, mesh, gt_v, gt_j, local = known_hand(open_hand, "left", frames=61, fps=60.0)
    models = tmp_path / "models"
    init, disp = oracle_init_net(local), zero_disp_net(HandModel(open_hand))
    save_model(init, models / "init.pt", oracle_inputs(init, open_hand_path, cube_points=CUBE_POINTS))
    save_model(disp, models / "disp.pt", oracle_inputs(disp, open_hand_path, sphere_k=SPHERE_K))
    arrays = {"wrist_transl": traj.wrist_pos, "wrist_orient": traj.wrist_orient, "object_transl": traj.object_transl,
              "object_orient": matrix_to_axis_angle(traj.object_rot), "fps": traj.fps}
    np.savez(tmp_path / "traj.npz", **arrays)
    mesh.export(tmp_path / "box.stl")
    yield {"dir": tmp_path, "models": models, "arrays": arrays, "gt_v": gt_v, "gt_j": gt_j, "hand": open_hand_path}
    torch.set_num_threads(threads)


def _args(p, out, params: str | None = "predict:\n  seed: 0\n" + KNOWN_FIT, **over):
    """The command line; ``params`` (None: none) is written to the --params file."""
    args = {"--trajectory": p["dir"] / "traj.npz", "--object": p["dir"] / "box.stl", "--out": out,
            "--side": "left", "--model": p["models"], "--hand": p["hand"], "--params": p["dir"] / "params.yaml"}
    args.update(over)
    if params is not None:
        (p["dir"] / "params.yaml").write_text(params)
    return ["predict"] + [str(x) for kv in args.items() if kv[1] is not None for x in kv]


@pytest.fixture()
def fed(monkeypatch):
    """The shapes of the cube and sphere inputs the networks are called with."""
    shapes = {"cube": set(), "sphere": set()}
    init_forward, disp_forward = JointInitNet.forward, JointDisplacementNet.forward

    def init_spy(self, traj, cube, cube_valid, betas=None):
        shapes["cube"].add(tuple(cube.shape[2:]))
        return init_forward(self, traj, cube, cube_valid, betas)

    def disp_spy(self, init_joints, sphere, sphere_mask):
        shapes["sphere"].add(tuple(sphere.shape[2:]))
        return disp_forward(self, init_joints, sphere, sphere_mask)

    monkeypatch.setattr(JointInitNet, "forward", init_spy)
    monkeypatch.setattr(JointDisplacementNet, "forward", disp_spy)
    return shapes


@pytest.mark.parametrize("project_params", [False, True])
def test_predict_without_params_feeds_the_models_settings(inputs, tmp_path, monkeypatch, fed, project_params):
    """No --params: ./params.yaml when there is one, else none at all; either way the
    networks get the point counts their files record (not the params.yaml or dataclass
    defaults of 128 / 64)."""
    monkeypatch.chdir(tmp_path)
    if project_params:
        (tmp_path / "params.yaml").write_text("predict:\n  seed: 0\n" + KNOWN_FIT)
    assert (tmp_path / "params.yaml").is_file() is project_params
    out = tmp_path / "out"
    assert main(_args(inputs, out, params=None, **{"--params": None})) == 0
    assert fed == {"cube": {(CUBE_POINTS, 6)}, "sphere": {(21, SPHERE_K, 6)}}, fed
    with np.load(out / "hands.npz") as data:
        # the networks' joints are the known hand's whatever the fit weights
        np.testing.assert_allclose(data["network_joints"], inputs["gt_j"], atol=5e-5)
        if project_params:
            err = np.linalg.norm(data["joints"] - inputs["gt_j"], axis=-1) * 1e3
            assert err.mean() < 0.5, err.mean()


@pytest.mark.parametrize("params, message", [
    ("sensor:\n  sphere:\n    k: 128\n", f"sensor.sphere.k is 128 but {{models}}/disp.pt was trained with {SPHERE_K}"),
    ("train_init:\n  cube_points: 128\n",
     f"train_init.cube_points is 128 but {{models}}/init.pt was trained with {CUBE_POINTS}"),
    ("frames:\n  fps: 60\n", "frames.fps is 60 but {models}/init.pt was trained with 30"),
    ("sensor:\n  cube:\n    side: 0.24\n", "sensor.cube.side is 0.24 but {models}/init.pt was trained with 0.18"),
    ("sensor:\n  cube:\n    center: [-0.12, -0.12, 0.0]\n", "sensor.cube.center is [-0.12, -0.12, 0] but "
                                                           "{models}/init.pt was trained with ["),
])
def test_predict_refuses_params_that_disagree_with_the_models(inputs, capsys, params, message):
    p = inputs
    assert main(_args(p, p["dir"] / "out", params=params)) == 2
    err = capsys.readouterr().err.strip()
    expected = f"gears: error: {p['dir'] / 'params.yaml'}: " + message.format(models=p["models"])
    assert err.startswith(expected) and "\n" not in err, err
    assert not (p["dir"] / "out").exists()


def test_predict_accepts_params_that_agree_with_the_models(inputs):
    p = inputs
    agree = (f"frames:\n  fps: 30\ntrain_init:\n  cube_points: {CUBE_POINTS}\nsensor:\n  cube:\n    side: 0.18\n"
             f"    center: null\n  sphere:\n    radius: 0.025\n    k: {SPHERE_K}\n" + KNOWN_FIT)
    assert main(_args(p, p["dir"] / "out", params=agree)) == 0


def test_predict_refuses_another_hand_model(inputs, open_hand, tmp_path, capsys):
    other = tmp_path / "other_hand.pkl"
    write_hand_model(open_hand, other)
    data = other.read_bytes()
    other.write_bytes(data)                     # the same model: accepted
    assert main(_args(inputs, tmp_path / "out", **{"--hand": other})) == 0
    from dataclasses import replace

    write_hand_model(replace(open_hand, v_template=open_hand.v_template * 1.01), other)
    assert main(_args(inputs, tmp_path / "out2", **{"--hand": other})) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"gears: error: --hand: {other} has sha256 ") and "was trained with a hand model" in err


def test_predict_writes_hands_and_meshes(inputs, capsys):
    out = inputs["dir"] / "out"
    assert main(_args(inputs, out)) == 0
    assert "61 frames (left hand, 60 fps)" in capsys.readouterr().out
    with np.load(out / "hands.npz") as data:
        assert data["joints"].shape == (61, 21, 3) and data["vertices"].shape == inputs["gt_v"].shape
        assert data["global_orient"].shape == (61, 3) and data["hand_pose"].shape == (61, 45)
        assert data["betas"].shape == (10,) and data["transl"].shape == (61, 3)
        err = np.linalg.norm(data["joints"] - inputs["gt_j"], axis=-1) * 1e3
        assert err.mean() < 0.5, err.mean()
        faces = data["faces"]
    plys = sorted((out / "meshes").glob("hand_*.ply"))
    assert len(plys) == 61
    mesh = trimesh.load(plys[10], process=False)
    np.testing.assert_allclose(mesh.vertices, np.load(out / "hands.npz")["vertices"][10], atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, faces)


@pytest.mark.parametrize("case, message", [
    ("nan", "'wrist_orient' contains NaN"),
    ("length", "'object_transl' has shape (60, 3), expected (61, 3)"),
    ("mesh", "unknown mesh format '.xyz'"),
    ("model", "init.pt: model file not found"),
    ("betas_nan", "'betas' contains NaN"),
    ("betas_count", "betas has 3 values, the hand model has 10"),
])
def test_predict_bad_inputs_give_one_line_errors(inputs, capsys, case, message):
    p = inputs
    over = {}
    arrays = dict(p["arrays"])
    if case == "nan":
        arrays["wrist_orient"] = arrays["wrist_orient"].copy()
        arrays["wrist_orient"][3, 1] = np.nan
    if case == "length":
        arrays["object_transl"] = arrays["object_transl"][:-1]
    if case.startswith("betas"):
        arrays["betas"] = np.array([0.1, np.nan, 0.0] if case == "betas_nan" else [0.1, 0.2, 0.0])
    np.savez(p["dir"] / "traj.npz", **arrays)
    if case == "mesh":
        (p["dir"] / "box.xyz").write_text("0 0 0\n")
        over["--object"] = p["dir"] / "box.xyz"
    if case == "model":
        over["--model"] = p["dir"] / "nowhere"
    assert main(_args(p, p["dir"] / "out", **over)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gears: error: ") and message in err and "\n" not in err, err
    assert not (p["dir"] / "out").exists()


def test_predict_holds_a_given_shape(inputs):
    """The trajectory's optional betas are the fitted hand's shape, exactly."""
    p = inputs
    betas = np.array([-0.85, -1.4, 0.2, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    np.savez(p["dir"] / "traj.npz", **p["arrays"], betas=betas)
    out = p["dir"] / "shaped"
    assert main(_args(p, out)) == 0
    with np.load(out / "hands.npz") as data:
        np.testing.assert_allclose(data["betas"], betas, atol=1e-12)


def test_predict_a_folder_of_trajectories_gives_each_the_single_prediction(inputs, tmp_path, capsys):
    p = inputs
    single = tmp_path / "single"
    assert main(_args(p, single) + ["--no-meshes"]) == 0
    trajs, meshes = tmp_path / "trajs", tmp_path / "meshes_in"
    trajs.mkdir()
    meshes.mkdir()
    for name in ("a", "b"):
        (trajs / f"{name}.npz").write_bytes((p["dir"] / "traj.npz").read_bytes())
        (meshes / f"{name}.stl").write_bytes((p["dir"] / "box.stl").read_bytes())
    out = tmp_path / "many"
    args = _args(p, out, **{"--trajectory": None, "--object": meshes})
    assert main(args + ["--trajectories", str(trajs), "--no-meshes"]) == 0
    assert sorted(x.name for x in out.iterdir()) == ["a", "b"]
    with np.load(single / "hands.npz") as want:
        for name in ("a", "b"):
            with np.load(out / name / "hands.npz") as got:
                np.testing.assert_array_equal(got["joints"], want["joints"])
                assert str(got["object_name"]) == name
    # a folder of meshes missing one is refused before any work
    (meshes / "b.stl").unlink()
    capsys.readouterr()
    assert main(args + ["--trajectories", str(trajs)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"gears: error: {meshes}: no mesh for trajectory b.npz (expected b.ply, .obj or .stl)", err
    both = _args(p, out) + ["--trajectories", str(trajs)]
    assert main(both) == 2
    assert "give --trajectory FILE or --trajectories DIR" in capsys.readouterr().err


def test_predict_video_plays_the_prediction_at_about_30_fps(inputs, tmp_path):
    import imageio.v2 as imageio

    out = tmp_path / "out"
    assert main(_args(inputs, out) + ["--no-meshes", "--video"]) == 0
    reader = imageio.get_reader(out / "video.mp4")
    try:   # 61 frames at 60 fps: every second one, at 30 fps
        assert reader.count_frames() == 31 and reader.get_meta_data()["fps"] == pytest.approx(30.0)
        image = reader.get_data(15)
    finally:
        reader.close()
    assert ((image < 240).any(-1).mean()) > 0.01             # something was drawn on the white background
