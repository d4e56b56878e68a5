"""``gears bench train``: speed of the networks and of MANO fitting on this machine.

Prints (median and best of ``repeats`` runs, seconds): one training step (forward + backward +
Adam) of each network at batch 16 x 30 frames for each profile (default and paper), and the
inference path for one 30-frame window (random inputs; ``sphere_fill`` of the sphere points
valid): initializer + displacement network forward (default profile) and
:func:`model.fit_mano.fit_mano`. Run it with ``--threads 1`` and ``--threads 2`` to compare
torch thread counts.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from model.disp_net import JointDisplacementNet, template_joints
from model.fit_mano import fit_mano
from model.init_net import JointInitNet
from model.profiles import disp_net_profile, init_net_profile
from pipeline.errors import UserError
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


def run_train_bench(hand_path: str | Path, threads: int | None = None, repeats: int = 5,
                    profiles: Sequence[str] = ("default", "paper"), sphere_fill: float = 0.5) -> dict:
    """Run and print the benchmark on ``threads`` torch threads (None: torch's default);
    returns the figures, (median, best) seconds each: ``{profile}_init_step``,
    ``{profile}_disp_step``, ``window_forward``, ``window_fit``."""
    unknown = [p for p in profiles if p not in SENSOR_SIZES]
    if unknown:
        raise UserError(f"--profiles: unknown profile {unknown[0]!r} (known: {', '.join(SENSOR_SIZES)})")
    if not 0.0 <= sphere_fill <= 1.0:
        raise UserError(f"--sphere-fill must be in [0, 1], got {sphere_fill}")
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(0)
    hand = load_hand_model(hand_path)
    template = template_joints(hand)
    figures = {}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, sphere fill {sphere_fill}")
    for name in profiles:
        n, k = SENSOR_SIZES[name]
        batch = _batch(16, 30, n, k, template, sphere_fill)
        init_net = JointInitNet(**init_net_profile(name)).train()
        disp_net = JointDisplacementNet(template, **disp_net_profile(name)).train()
        opt_i = torch.optim.Adam(init_net.parameters())
        opt_d = torch.optim.Adam(disp_net.parameters())
        med, best = _timed(_train_step(init_net, opt_i, lambda: init_net(
            batch["traj"], batch["cube"], batch["cube_valid"]).square().mean()), repeats)
        figures[f"{name}_init_step"] = (med, best)
        print(f"{name:8s} init net train step, batch 16x30, N={n}: median {med:.3f} s, best {best:.3f} s")
        med, best = _timed(_train_step(disp_net, opt_d, lambda: disp_net(
            batch["init_joints"], batch["sphere"], batch["sphere_mask"]).displacement.square().mean()), repeats)
        figures[f"{name}_disp_step"] = (med, best)
        print(f"{name:8s} disp net train step, batch 16x30, K={k}: median {med:.3f} s, best {best:.3f} s")

    n, k = SENSOR_SIZES["default"]
    one = _batch(1, 30, n, k, template, sphere_fill)
    init_net = JointInitNet(**init_net_profile("default")).eval()
    disp_net = JointDisplacementNet(template, **disp_net_profile("default")).eval()

    def forward():
        with torch.no_grad():
            init_net(one["traj"], one["cube"], one["cube_valid"])
            return disp_net(one["init_joints"], one["sphere"], one["sphere_mask"]).joints

    med_f, best_f = _timed(forward, repeats)
    figures["window_forward"] = (med_f, best_f)
    print(f"window of 30 frames: networks forward (default profile) median {med_f:.3f} s, best {best_f:.3f} s")
    g = torch.Generator().manual_seed(1)
    pose = torch.randn(45, generator=g) * 0.3 + torch.linspace(0, 1, 30)[:, None] * torch.randn(45, generator=g) * 0.3
    betas = torch.randn(1, 10, generator=g) * 0.8
    target = hand(torch.randn(30, 3, generator=g) * 0.1, pose, betas.expand(30, -1)).joints
    target = target + torch.randn(target.shape, generator=g) * 0.002  # 2 mm of network-like error
    med_m, best_m = _timed(lambda: fit_mano(hand, target), repeats)
    figures["window_fit"] = (med_m, best_m)
    print(f"window of 30 frames: fit_mano median {med_m:.3f} s, best {best_m:.3f} s; "
          f"total median {med_f + med_m:.3f} s")
    return figures
