"""Network size profiles: "paper" (the published sizes, for a GPU) and "default" (the CPU
profile the default ``params.yaml`` trains in minutes on 2 cores)."""

from __future__ import annotations


def init_net_profile(name: str) -> dict:
    """JointInitNet constructor args: "paper" = the published sizes; "default" = the CPU
    profile (the initializer is cheap, so the same sizes)."""
    profiles = {
        "paper": {"object_hidden": [64, 128], "object_dim": 64, "hidden": [128, 256, 128], "dropout": 0.1},
        "default": {"object_hidden": [64, 128], "object_dim": 64, "hidden": [128, 256, 128], "dropout": 0.1},
    }
    if name not in profiles:
        raise ValueError(f"unknown init_net profile {name!r}; known: {', '.join(profiles)}")
    return profiles[name]


def disp_net_profile(name: str) -> dict:
    """JointDisplacementNet constructor args (template_joints aside): "paper" = the
    published sizes (d=256, 4 heads, 2 blocks, FFN 512); "default" = the CPU profile
    (d=64, 1 block, FFN 128)."""
    profiles = {
        "paper": {"point_widths": [64, 128, 128], "embed_widths": [64, 128], "heads": 4, "blocks": 2,
                  "ffn": 512, "dropout": 0.1},
        "default": {"point_widths": [32, 64, 32], "embed_widths": [32, 32], "heads": 4, "blocks": 1,
                    "ffn": 128, "dropout": 0.1},
    }
    if name not in profiles:
        raise ValueError(f"unknown disp_net profile {name!r}; known: {', '.join(profiles)}")
    return profiles[name]
