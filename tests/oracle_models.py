"""Networks with known outputs for end-to-end tests: an initializer whose last layer is zero
with its bias set to fixed joints (every frame gets exactly those), and a displacement
network whose output layer is zero (displacement exactly 0)."""

from __future__ import annotations

import numpy as np
import torch

from model.disp_net import JointDisplacementNet, template_joints
from model.init_net import JointInitNet
from model.profiles import disp_net_profile, init_net_profile
from model.training import start_at_mean_pose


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
