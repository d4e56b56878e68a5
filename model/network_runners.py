"""Running the two networks over a whole segment: the initializer per frame in chunks, the
displacement network over overlapping windows (averaged)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from model.dataset import window_starts
from model.disp_net import JointDisplacementNet
from model.init_net import JointInitNet


@dataclass
class NetworkJoints:
    """Joints (T,21,3) in the wrist frame at the model's rate: init (the initializer's) and
    full (after the displacement network and any refinement rounds)."""

    init: np.ndarray
    full: np.ndarray


def run_init_net(net: JointInitNet, traj_feature: np.ndarray, cube: np.ndarray, valid: np.ndarray,
                 chunk_frames: int = 512, betas: np.ndarray | None = None) -> np.ndarray:
    """Initialized joints (T,21,3) float32, wrist frame, from traj (T,252), cube (T,N,6),
    valid (T,) and the subject's shape betas (S,) (None: unknown; read only by a network
    with a shape input); the network is per frame, run ``chunk_frames`` at a time on its device."""
    out = []
    dev = next(net.parameters()).device
    shape = None
    if betas is not None and net.shape_dim:
        if len(betas) != net.shape_dim:
            raise ValueError(f"betas has {len(betas)} values, the initializer reads {net.shape_dim}")
        shape = torch.as_tensor(np.asarray(betas, np.float32))[None].to(dev)
    with torch.no_grad():
        for a in range(0, len(traj_feature), chunk_frames):
            sl = slice(a, a + chunk_frames)
            x = (torch.as_tensor(v[sl])[None].to(dev) for v in (traj_feature, cube, valid))
            out.append(net(*x, shape)[0].cpu().numpy())
    return np.concatenate(out).astype(np.float32)


def window_plan(frames: int, window: int, stride: int) -> list[tuple[int, int]]:
    """(start, length) of the windows covering ``frames`` frames: every ``stride`` frames
    plus one ending at the last frame; one window of all frames when there are fewer than
    ``window``."""
    if frames <= window:
        return [(0, frames)]
    return [(s, window) for s in window_starts(frames, window, stride)]


def run_disp_net(net: JointDisplacementNet, init_joints: np.ndarray, sphere: np.ndarray, mask: np.ndarray,
                 window: int = 30, stride: int = 15, batch_windows: int = 8) -> np.ndarray:
    """Refined joints (T,21,3) float32, wrist frame: the network over windows of ``window``
    frames (cut to its max_frames) every ``stride``, each frame the mean of the windows
    holding it (run on the network's device). init_joints (T,21,3); sphere (T,21,K,6); mask (T,21,K)."""
    t = len(init_joints)
    window = min(window, int(net.positional.shape[0]))
    plan = window_plan(t, window, max(1, stride))
    total = np.zeros((t, 21, 3), np.float64)
    count = np.zeros(t, np.int64)
    dev = next(net.parameters()).device
    with torch.no_grad():
        for b in range(0, len(plan), batch_windows):
            group = plan[b: b + batch_windows]
            length = group[0][1]
            sl = [slice(s, s + length) for s, _ in group]
            out = net(*(torch.as_tensor(np.stack([a[x] for x in sl])).to(dev)
                        for a in (init_joints, sphere, mask))).joints.cpu().numpy()
            for x, joints in zip(sl, out):
                total[x] += joints
                count[x] += 1
    return (total / count[:, None, None]).astype(np.float32)
