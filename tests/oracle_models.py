"""Networks with known outputs for end-to-end tests: an initializer whose last layer is zero
with its bias set to fixed joints (every frame gets exactly those), and a displacement
network whose output layer is zero (displacement exactly 0); the records of what such networks
"were trained on" (:func:`oracle_inputs`) and the predictor settings they give."""

from __future__ import annotations

import numpy as np
import torch

from model.disp_net import JointDisplacementNet, template_joints
from model.init_net import JointInitNet
from model.model_inputs import (TRAJECTORY_FEATURE, CubeInputs, SensorSettings, TrainedInputs, file_sha256,
                                sensor_settings)
from model.profiles import disp_net_profile, init_net_profile
from model.training import start_at_mean_pose
from pipeline.data.sensor_cache import rest_cube_center


def oracle_init_net(joints_local: np.ndarray) -> JointInitNet:
    """A JointInitNet that outputs ``joints_local`` (21,3) (wrist frame, wrist 0) for every frame."""
    torch.manual_seed(0)
    net = JointInitNet(**init_net_profile("default"))
    start_at_mean_pose(net, np.asarray(joints_local), weight_scale=0.0)
    return net.eval()


def zero_disp_net(hand, bias=None) -> JointDisplacementNet:
    """A JointDisplacementNet of the default profile whose output is the constant ``bias`` (3,)
    metres in each joint's template frame (default 0: no displacement)."""
    torch.manual_seed(0)
    net = JointDisplacementNet(template_joints(hand), **disp_net_profile("default"))
    with torch.no_grad():
        net.out.weight.zero_()
        bias = torch.zeros(3) if bias is None else torch.as_tensor(bias, dtype=torch.float32)
        net.out.bias.copy_(bias / net.length_scale)  # the output layer is in length units
    return net.eval()


ORACLE_CUBE = dict(side=0.18, points=128, max_wrist_distance=0.2)
ORACLE_SPHERE = dict(radius=0.025, k=64)


def oracle_inputs(net, hand_path, fps: float = 30.0, sample_points: int = 8192, sample_seed: int = 0,
                  center=None, cube_points: int = ORACLE_CUBE["points"], sphere_k: int = ORACLE_SPHERE["k"]
                  ) -> TrainedInputs:
    """A record for ``net`` (an initializer: the cube sensor, centre default the rest hand's;
    a displacement network: the sphere sensor) trained with the hand file ``hand_path``."""
    common = dict(fps=fps, hand_sha256=file_sha256(hand_path), length_scale=net.length_scale,
                  sample_points=sample_points, sample_seed=sample_seed)
    if isinstance(net, JointInitNet):
        center = rest_cube_center(hand_path) if center is None else tuple(center)
        cube = CubeInputs(ORACLE_CUBE["side"], center, cube_points, ORACLE_CUBE["max_wrist_distance"])
        return TrainedInputs(**common, cube=cube, trajectory_feature=dict(TRAJECTORY_FEATURE))
    return TrainedInputs(**common, sphere_radius=ORACLE_SPHERE["radius"], sphere_k=sphere_k)


def oracle_settings(init_net, disp_net, hand_path, **kw) -> SensorSettings:
    """The predictor settings of :func:`oracle_inputs` records of the two networks."""
    disp = None if disp_net is None else ("disp", oracle_inputs(disp_net, hand_path, **kw))
    return sensor_settings(("init", oracle_inputs(init_net, hand_path, **kw)), disp)
