"""The model file: weights, the constructor config that rebuilds them, and what the network
was trained on.

A model file is ``torch.save({"kind", "config", "state_dict", "inputs"})``, read back with
``torch.load(weights_only=True)`` (torch's restricted unpickler: tensors and plain
containers only, never arbitrary objects). ``inputs`` is a
:class:`model.model_inputs.TrainedInputs` as plain containers: the frame rate, sensors,
object sample, length scale, trajectory-feature layout and hand model hash the network was
trained with. A file without it (written before models recorded their inputs) is refused.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from model.disp_net import JointDisplacementNet
from model.init_net import JointInitNet
from model.model_inputs import TrainedInputs
from pipeline.atomic import atomic_write_bytes
from pipeline.errors import UserError


class ModelFileError(UserError, ValueError):
    """A model file that is missing, unreadable, of an unknown kind or of the old format
    (without the record of its training inputs)."""


@dataclass(frozen=True)
class SavedModel:
    """A model file read back: the network (eval mode), what it was trained on, its path."""

    net: nn.Module
    inputs: TrainedInputs
    path: Path


def model_kinds() -> dict[str, type[nn.Module]]:
    """Network class by the name stored in a model file."""
    return {"JointInitNet": JointInitNet, "JointDisplacementNet": JointDisplacementNet}


def build_model(kind: str, config: dict) -> nn.Module:
    """A fresh network of ``kind`` (a :func:`model_kinds` name) from its constructor args."""
    kinds = model_kinds()
    if kind not in kinds:
        raise ModelFileError(f"unknown model kind {kind!r}; known: {', '.join(kinds)}")
    return kinds[kind](**config)


def model_record(model: nn.Module, inputs: TrainedInputs) -> dict:
    """What a model file holds: kind, config (constructor args), weights and the training
    inputs (whose length scale must be the network's)."""
    if inputs.length_scale != model.length_scale:
        raise ValueError(f"the record's length_scale {inputs.length_scale} is not the network's {model.length_scale}")
    return {"kind": type(model).__name__, "config": model.config, "state_dict": model.state_dict(),
            "inputs": inputs.to_dict()}


def torch_bytes(obj) -> bytes:
    """``torch.save(obj)`` as bytes. Saved to a file, torch names the archive's records after
    the file, so an atomic write's random temporary name would make the same weights give
    different bytes (and DVC hashes) on every run; saved to a buffer they are always the same."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def save_model(model: nn.Module, path: str | Path, inputs: TrainedInputs) -> Path:
    """Write ``model`` (a JointInitNet or JointDisplacementNet) and what it was trained on
    atomically to ``path``; the same weights and record give the same bytes."""
    path = Path(path)
    atomic_write_bytes(path, torch_bytes(model_record(model, inputs)))
    return path


def load_model(path: str | Path, map_location: str | torch.device = "cpu") -> SavedModel:
    """Rebuild the network saved by :func:`save_model` (in eval mode), with its record."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file not found")
    try:
        record = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or foreign files
        raise ModelFileError(f"{path}: not a readable model file ({type(exc).__name__}: {exc})") from None
    if not isinstance(record, dict) or not {"kind", "config", "state_dict"} <= set(record):
        raise ModelFileError(f"{path}: not a model file (expected kind, config and state_dict)")
    if "inputs" not in record:
        raise ModelFileError(f"{path}: an old model file that does not record what it was trained on "
                             f"(frame rate, sensors, hand model); retrain it (dvc repro)")
    try:
        inputs = TrainedInputs.from_dict(record["inputs"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: unreadable record of the training inputs ({type(exc).__name__}: {exc})") from None
    try:
        model = build_model(record["kind"], record["config"])
        model.load_state_dict(record["state_dict"])
    except ModelFileError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    except (TypeError, RuntimeError) as exc:
        raise ModelFileError(f"{path}: config and weights do not match ({exc})") from None
    if inputs.length_scale != model.length_scale:
        raise ModelFileError(f"{path}: records length_scale {inputs.length_scale} but the network has "
                             f"{model.length_scale}")
    return SavedModel(model.eval(), inputs, path)
