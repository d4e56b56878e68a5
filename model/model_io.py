"""The model file: weights plus the constructor config that rebuilds them.

A model file is ``torch.save({"kind", "config", "state_dict"})``, read back with
``torch.load(weights_only=True)`` (torch's restricted unpickler: tensors and plain
containers only, never arbitrary objects).
"""

from __future__ import annotations

import io
from pathlib import Path

import torch
from torch import nn

from model.disp_net import JointDisplacementNet
from model.init_net import JointInitNet
from pipeline.atomic import atomic_write_bytes


class ModelFileError(ValueError):
    """A model file that is missing, unreadable or of an unknown kind."""


def model_kinds() -> dict[str, type[nn.Module]]:
    """Network class by the name stored in a model file."""
    return {"JointInitNet": JointInitNet, "JointDisplacementNet": JointDisplacementNet}


def build_model(kind: str, config: dict) -> nn.Module:
    """A fresh network of ``kind`` (a :func:`model_kinds` name) from its constructor args."""
    kinds = model_kinds()
    if kind not in kinds:
        raise ModelFileError(f"unknown model kind {kind!r}; known: {', '.join(kinds)}")
    # files written before the networks took lengths in units of length_scale worked in
    # metres: read them as such rather than with today's default scale
    return kinds[kind](**{"length_scale": 1.0, **config})


def model_record(model: nn.Module) -> dict:
    """What a model file holds: kind, config (constructor args) and weights."""
    return {"kind": type(model).__name__, "config": model.config, "state_dict": model.state_dict()}


def torch_bytes(obj) -> bytes:
    """``torch.save(obj)`` as bytes. Saved to a file, torch names the archive's records after
    the file, so an atomic write's random temporary name would make the same weights give
    different bytes (and DVC hashes) on every run; saved to a buffer they are always the same."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def save_model(model: nn.Module, path: str | Path) -> Path:
    """Write ``model`` (a JointInitNet or JointDisplacementNet) atomically to ``path``; the
    same weights give the same bytes."""
    path = Path(path)
    atomic_write_bytes(path, torch_bytes(model_record(model)))
    return path


def load_model(path: str | Path, map_location: str | torch.device = "cpu") -> nn.Module:
    """Rebuild the network saved by :func:`save_model` (in eval mode)."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file not found")
    try:
        record = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or foreign files
        raise ModelFileError(f"{path}: not a readable model file ({type(exc).__name__}: {exc})") from None
    if not isinstance(record, dict) or not {"kind", "config", "state_dict"} <= set(record):
        raise ModelFileError(f"{path}: not a model file (expected kind, config and state_dict)")
    try:
        model = build_model(record["kind"], record["config"])
        model.load_state_dict(record["state_dict"])
    except ModelFileError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    except (TypeError, RuntimeError) as exc:
        raise ModelFileError(f"{path}: config and weights do not match ({exc})") from None
    return model.eval()
