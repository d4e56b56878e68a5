"""Running stage modules in-process the way DVC runs them: in the project's folder, one torch
thread (as the stages' workers), the caller's folder and thread count restored after."""

from __future__ import annotations

import os
from pathlib import Path

import torch


def run_stages(root: str | Path, *stages) -> None:
    """Each of ``stages`` (modules with ``main() -> int``) in turn from ``root``; each must
    return 0."""
    cwd, threads = os.getcwd(), torch.get_num_threads()
    os.chdir(root)
    torch.set_num_threads(1)
    try:
        for stage in stages:
            assert stage.main() == 0, stage.__name__
    finally:
        os.chdir(cwd)
        torch.set_num_threads(threads)
