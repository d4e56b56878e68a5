"""ManipNet's network (facts: ../shared/BASELINES.md, CPU-sized): three linear encoders (hand
pose, trajectory, sensors) each to ``encoder`` features with ReLU, concatenated, ``layers``
dense-residual ReLU layers of that width (each layer's output summed with its input), dropout
on the hidden layers,
a linear output. Inputs and outputs are z-scored with statistics held as buffers (so the
model file carries them; ``set_stats`` fills them from the training set)."""

from __future__ import annotations

import torch
from torch import nn


class ManipNet(nn.Module):
    """pose (B,pose_dim), traj (B,traj_dim), sensors (B,sensor_dim) -> (B,out_dim) in
    z-scored output units (:meth:`denormalize` gives physical units)."""

    def __init__(self, pose_dim: int, traj_dim: int, sensor_dim: int, out_dim: int, encoder: int = 256,
                 layers: int = 3, dropout: float = 0.3) -> None:
        super().__init__()
        self.config = {"pose_dim": pose_dim, "traj_dim": traj_dim, "sensor_dim": sensor_dim, "out_dim": out_dim,
                       "encoder": encoder, "layers": layers, "dropout": dropout}
        self.encoders = nn.ModuleList([nn.Linear(d, encoder) for d in (pose_dim, traj_dim, sensor_dim)])
        width = 3 * encoder
        self.hidden = nn.ModuleList([nn.Linear(width, width) for _ in range(layers)])
        self.dropout = nn.Dropout(dropout)
        self.out = nn.Linear(width, out_dim)
        for name, dim in (("pose", pose_dim), ("traj", traj_dim), ("sensors", sensor_dim), ("target", out_dim)):
            self.register_buffer(f"{name}_mean", torch.zeros(dim))
            self.register_buffer(f"{name}_std", torch.ones(dim))
        self.register_buffer("start_pose", torch.zeros(pose_dim))   # the rollout's first hand (set by training)

    def set_stats(self, stats: dict[str, tuple[torch.Tensor, torch.Tensor]]) -> None:
        """stats: {pose|traj|sensors|target: (mean (D,), std (D,))} (stds floored by the caller)."""
        for name, (mean, std) in stats.items():
            getattr(self, f"{name}_mean").copy_(mean)
            getattr(self, f"{name}_std").copy_(std.clamp_min(1e-6))

    def normalize(self, name: str, x: torch.Tensor, clip: float = 20.0) -> torch.Tensor:
        """z-scored ``x``; inputs (not the target) clipped to +-``clip`` (a rare value of a
        feature nearly constant in training must not blow the network up)."""
        z = (x - getattr(self, f"{name}_mean")) / getattr(self, f"{name}_std")
        return z if name == "target" else z.clamp(-clip, clip)

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        return y * self.target_std + self.target_mean

    def forward(self, pose: torch.Tensor, traj: torch.Tensor, sensors: torch.Tensor) -> torch.Tensor:
        """Physical inputs -> z-scored outputs (B,out_dim)."""
        parts = [enc(self.normalize(n, x))
                 for enc, n, x in zip(self.encoders, ("pose", "traj", "sensors"), (pose, traj, sensors))]
        h = torch.relu(torch.cat(parts, -1))
        for layer in self.hidden:
            h = h + torch.relu(layer(self.dropout(h)))
        return self.out(self.dropout(h))
