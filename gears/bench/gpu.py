"""The GPU check (``scripts/gpu_check.sh``): a few epochs of both networks in the ``paper``
profile on CUDA beside the ``default`` profile on the CPU, on the same windows; prints seconds
per epoch (the val pass included) and the last val loss of each.

Windows: the train / val windows of the caches (data/frames, data/cube, data/sphere) when they
exist, at most ``--windows`` / ``--windows // 4`` of them, else random windows of the same
shapes (``--synthetic``; the paper's 2000 cube and 300 sphere points in the paper rows; real
windows carry the caches' own). The loop is :func:`model.train.train` with the device set, the same
code the training stages run (checkpoints and logs go to a scratch folder). Without CUDA only
the CPU row is timed.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from functools import partial
from pathlib import Path

import torch
from torch.utils.data import Dataset, Subset

from model.dataset import WindowDataset
from model.disp_net import JointDisplacementNet, template_joints
from model.init_net import JointInitNet
from model.losses import disp_batch_loss, init_batch_loss
from model.profiles import disp_net_profile, init_net_profile
from model.train import TrainConfig, seed_everything, train
from model.training import DispTrainParams, InitTrainParams, mean_joints, start_at_mean_pose
from pipeline.errors import exit_process
from pipeline.hand.layer import load_hand_model

# the paper's settings (params.yaml's comment on the training sections)
PAPER = {"batch_size": 16, "lr": 5e-4, "cube_points": 2000, "sphere_k": 300}


class RandomWindows(Dataset):
    """``n`` random windows of ``frames`` frames with the training batches' keys and shapes
    (cube ``points`` per frame, ``k`` sphere points per joint); learnable: the target joints
    are the init joints plus a function of the sphere points."""

    def __init__(self, n: int, frames: int, points: int, k: int, seed: int) -> None:
        self.n, self.frames, self.points, self.k, self.seed = n, frames, points, k, seed

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + i)
        t, k = self.frames, self.k
        init = torch.randn(t, 21, 3, generator=g) * 0.03
        init[:, 0] = 0
        sphere = torch.randn(t, 21, k, 6, generator=g) * 0.01
        joints = init + sphere[..., :3].mean(-2)
        joints[:, 0] = 0
        return {"traj": torch.randn(t, 252, generator=g), "cube": torch.randn(t, self.points, 6, generator=g) * 0.05,
                "cube_valid": torch.ones(t, dtype=torch.bool), "joints": joints, "init_joints": init,
                "sphere": sphere, "sphere_mask": torch.rand(t, 21, k, generator=g) < 0.5}


def _cap(ds: Dataset, n: int) -> Dataset:
    return ds if len(ds) <= n else Subset(ds, range(n))


def _windows(args, net: str, profile: str, cfg) -> tuple[Dataset, Dataset, str]:
    """(train, val, where from) for ``net`` ("init" | "disp") in ``profile``."""
    k = PAPER["sphere_k"] if profile == "paper" else 64
    points = PAPER["cube_points"] if profile == "paper" else cfg.cube_points if net == "init" else 128
    real = not args.synthetic and all(Path(d).is_dir() for d in (args.frames_dir, args.cube_dir, args.sphere_dir))
    if not real:
        return (RandomWindows(args.windows, cfg.window, points, k, 0),
                RandomWindows(max(1, args.windows // 4), cfg.window, points, k, 1), "random windows")
    kw = dict(window=cfg.window, stride=cfg.stride, include_synthetic=False)
    if net == "init":
        kw.update(cube_points=points)
    else:
        kw.update(sphere_dir=args.sphere_dir, with_cube=False)
    sets = [WindowDataset(args.frames_dir, args.cube_dir, (split,), **kw) for split in ("train", "val")]
    return _cap(sets[0], args.windows), _cap(sets[1], max(1, args.windows // 4)), f"{args.frames_dir} windows"


def _template() -> torch.Tensor:
    """A plausible rest hand (21,3) for the displacement net: joints along five fingers."""
    fingers = torch.tensor([[-0.02, 0.0, 0.08], [0.0, 0.0, 0.09], [0.02, 0.0, 0.085], [0.04, 0.0, 0.075],
                            [0.045, -0.02, 0.02]])
    steps = torch.tensor([0.45, 0.7, 0.85, 1.0])
    return torch.cat([torch.zeros(1, 3), (fingers[:, None] * steps[None, :, None]).reshape(20, 3)])


def run_one(args, net: str, profile: str, device: str) -> dict:
    """Train ``net`` in ``profile`` on ``device`` for ``args.epochs`` epochs; its figures."""
    if net == "init":
        cfg = InitTrainParams(profile=profile, epochs=args.epochs)
    else:
        cfg = DispTrainParams(profile=profile, epochs=args.epochs, select_best=False)
    if profile == "paper":
        cfg = dataclasses.replace(cfg, batch_size=PAPER["batch_size"], lr=PAPER["lr"])
    train_set, val_set, source = _windows(args, net, profile, cfg)
    seed_everything(0)
    if net == "init":
        model = JointInitNet(**init_net_profile(profile))
        if isinstance(train_set, WindowDataset):
            start_at_mean_pose(model, mean_joints(train_set))
        loss = init_batch_loss
    else:
        hand = Path(args.hand)
        model = JointDisplacementNet(template_joints(load_hand_model(hand)) if hand.is_file() else _template(),
                                     **disp_net_profile(profile))
        loss = partial(disp_batch_loss, kind="distance")
    config = TrainConfig(epochs=args.epochs, batch_size=cfg.batch_size, lr=cfg.lr, t0=cfg.t0, eta_min=cfg.eta_min,
                         device=device, num_workers=0)
    with tempfile.TemporaryDirectory() as tmp:
        if device == "cuda":
            torch.cuda.synchronize()
        began = time.perf_counter()
        result = train(model, train_set, loss, config, Path(tmp) / "run", val_dataset=val_set, progress=False)
        if device == "cuda":
            torch.cuda.synchronize()
        seconds = time.perf_counter() - began
    return {"net": net, "profile": profile, "device": device, "windows": len(train_set), "val_windows": len(val_set),
            "batch": cfg.batch_size, "s_per_epoch": seconds / args.epochs,
            "val_loss": result.history[-1]["val/loss"], "source": source}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gpu_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--windows", type=int, default=256, help="train windows at most (val: a quarter)")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--synthetic", action="store_true", help="random windows even when the caches exist")
    parser.add_argument("--frames-dir", default="data/frames")
    parser.add_argument("--cube-dir", default="data/cube")
    parser.add_argument("--sphere-dir", default="data/sphere")
    parser.add_argument("--hand", default="data/hand/open_hand_right.pkl", help="the displacement net's template hand")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cuda = torch.cuda.is_available()
    print(f"torch {torch.__version__}; CPU: {args.threads} threads; "
          + (f"CUDA: {torch.cuda.get_device_name(0)}" if cuda else "CUDA: not available (timing the CPU only)"))
    runs = [("default", "cpu")] + ([("paper", "cuda")] if cuda else [])
    print(f"{'net':5s} {'profile':8s} {'device':6s} {'windows':>7s} {'batch':>5s} {'s/epoch':>8s} {'val loss':>10s}  data")
    for net in ("init", "disp"):
        for profile, device in runs:
            r = run_one(args, net, profile, device)
            print(f"{r['net']:5s} {r['profile']:8s} {r['device']:6s} {r['windows']:7d} {r['batch']:5d} "
                  f"{r['s_per_epoch']:8.2f} {r['val_loss']:10.4g}  {r['source']}", flush=True)
    return 0


if __name__ == "__main__":
    exit_process(main())
