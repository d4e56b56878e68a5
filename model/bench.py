"""Speed of the networks and of MANO fitting on this machine; prints the numbers.

    python -m model.bench [--hand data/hand/open_hand_right.pkl] [--threads N] [--repeats R]

Reports (median and best of R runs, seconds): one training step (forward + backward +
Adam) of each network at batch 16 x 30 frames for the default and the paper profile, and
the inference path for one 30-frame window (random inputs; ``--sphere-fill`` of the sphere
points valid): initializer + displacement network forward
(default profile) and :func:`model.fit_mano.fit_mano`.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from model.disp_net import JointDisplacementNet, template_joints
from model.fit_mano import fit_mano
from model.init_net import JointInitNet
from model.profiles import disp_net_profile, init_net_profile
from pipeline.hand.layer import load_hand_model

# (cube points N, sphere points K) per profile, as in params.yaml / the paper
SENSOR_SIZES = {"default": (256, 64), "paper": (2000, 300)}


def _timed(fn, repeats: int) -> tuple[float, float]:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times)


def _batch(b: int, t: int, n: int, k: int, template: torch.Tensor, fill: float) -> dict:
    g = torch.Generator().manual_seed(0)
    init = template + torch.randn(b, t, 21, 3, generator=g) * 0.005
    init[..., 0, :] = 0
    return {"traj": torch.randn(b, t, 252, generator=g), "cube": torch.randn(b, t, n, 6, generator=g) * 0.05,
            "cube_valid": torch.ones(b, t, dtype=torch.bool), "init_joints": init,
            "sphere": torch.randn(b, t, 21, k, 6, generator=g) * 0.01,
            "sphere_mask": torch.rand(b, t, 21, k, generator=g) < fill, "joints": init}


def _train_step(model, optimizer, loss_fn):
    def step():
        optimizer.zero_grad(set_to_none=True)
        loss_fn().backward()
        optimizer.step()
    return step


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", default="data/hand/open_hand_right.pkl")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profiles", nargs="+", default=["default", "paper"])
    ap.add_argument("--sphere-fill", type=float, default=0.5,
                    help="fraction of valid sphere points (near joints fill K, far ones are empty)")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    hand = load_hand_model(args.hand)
    template = template_joints(hand)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, sphere fill {args.sphere_fill}")
    for name in args.profiles:
        n, k = SENSOR_SIZES[name]
        batch = _batch(16, 30, n, k, template, args.sphere_fill)
        init_net = JointInitNet(**init_net_profile(name)).train()
        disp_net = JointDisplacementNet(template, **disp_net_profile(name)).train()
        opt_i = torch.optim.Adam(init_net.parameters())
        opt_d = torch.optim.Adam(disp_net.parameters())
        med, best = _timed(_train_step(init_net, opt_i, lambda: init_net(
            batch["traj"], batch["cube"], batch["cube_valid"]).square().mean()), args.repeats)
        print(f"{name:8s} init net train step, batch 16x30, N={n}: median {med:.3f} s, best {best:.3f} s")
        med, best = _timed(_train_step(disp_net, opt_d, lambda: disp_net(
            batch["init_joints"], batch["sphere"], batch["sphere_mask"]).displacement.square().mean()), args.repeats)
        print(f"{name:8s} disp net train step, batch 16x30, K={k}: median {med:.3f} s, best {best:.3f} s")

    n, k = SENSOR_SIZES["default"]
    one = _batch(1, 30, n, k, template, args.sphere_fill)
    init_net = JointInitNet(**init_net_profile("default")).eval()
    disp_net = JointDisplacementNet(template, **disp_net_profile("default")).eval()

    def forward():
        with torch.no_grad():
            init_net(one["traj"], one["cube"], one["cube_valid"])
            return disp_net(one["init_joints"], one["sphere"], one["sphere_mask"]).joints

    med_f, best_f = _timed(forward, args.repeats)
    print(f"window of 30 frames: networks forward (default profile) median {med_f:.3f} s, best {best_f:.3f} s")
    g = torch.Generator().manual_seed(1)
    pose = torch.randn(45, generator=g) * 0.3 + torch.linspace(0, 1, 30)[:, None] * torch.randn(45, generator=g) * 0.3
    betas = torch.randn(1, 10, generator=g) * 0.8
    target = hand(torch.randn(30, 3, generator=g) * 0.1, pose, betas.expand(30, -1)).joints
    target = target + torch.randn(target.shape, generator=g) * 0.002  # 2 mm of network-like error
    med_m, best_m = _timed(lambda: fit_mano(hand, target), args.repeats)
    print(f"window of 30 frames: fit_mano median {med_m:.3f} s, best {best_m:.3f} s; "
          f"total median {med_f + med_m:.3f} s")


if __name__ == "__main__":
    main()
