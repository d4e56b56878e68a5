"""Where the networks and the fits run: the ``device`` setting of the training, inference
and fitting sections of params.yaml (``auto`` | ``cpu`` | ``cuda``), resolved in one place.

``auto`` is CUDA when torch sees a GPU, else the CPU; ``cuda`` without one is refused with a
line naming the setting. On the CPU every computation is the one the code did before the
setting existed (moving a CPU tensor to the CPU is a no-op), so the default pipeline's
models and outputs are the same bytes.
"""

from __future__ import annotations

import torch

from pipeline.params import ParamsError

DEVICES = ("auto", "cpu", "cuda")


def check_device(value: str, name: str) -> None:
    """Refuse a ``{name}.device`` other than auto, cpu or cuda (ValueError: the params
    dataclasses' __post_init__ raise it, :func:`pipeline.params.dataclass_params` names the file)."""
    if value not in DEVICES:
        raise ValueError(f"{name}.device must be one of {', '.join(DEVICES)}, got {value!r}")


def resolve_device(value: str, name: str, source: str = "params.yaml") -> torch.device:
    """The torch device of the setting ``{name}.device`` = ``value`` (read from ``source``):
    cpu; cuda (refused when ``torch.cuda.is_available()`` is false); auto = cuda if available
    else cpu."""
    check_device(value, name)
    if value == "cuda" and not torch.cuda.is_available():
        raise ParamsError(f"{source}: {name}.device is cuda but torch sees no CUDA GPU "
                          f"(torch {torch.__version__}); use auto or cpu")
    if value == "auto":
        value = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(value)
