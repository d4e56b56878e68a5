"""The run-time choices of inference (params.yaml ``predict`` and ``fit_mano``), and what the
benchmark gives the methods (``evaluate.given_shape``).

What the networks must be fed (frame rate, sensors, object sample) is not here: it comes from
the model files (:mod:`model.model_inputs`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from model.device import check_device
from model.fit_mano import FitWeights
from pipeline.params import ParamsError, dataclass_params, section


@dataclass(frozen=True)
class FitParams:
    """params.yaml ``fit_mano``: iterations (L-BFGS outer steps), the regularizer and
    penetration weights (see :mod:`model.fit_mano`), penetration_steps (L-BFGS steps with
    the penetration term, after the joint fit), threads (torch, set by the caller) and workers
    (processes of the ``fit_mano`` stage, one object's segments each; ``gears predict`` fits
    in-process); device: the fits' (cpu | cuda | auto, :func:`model.device.resolve_device`)."""

    iterations: int = 5
    betas: float = 1000.0
    pose: float = 0.01
    smooth: float = 0.1
    accel: float = 0.01
    penetration: float = 3.0
    penetration_steps: int = 2
    threads: int = 1
    workers: int = 2
    device: str = "cpu"

    def __post_init__(self) -> None:
        check_device(self.device, "fit_mano")

    @property
    def weights(self) -> FitWeights:
        return FitWeights(self.betas, self.pose, self.smooth, self.accel, self.penetration)


@dataclass(frozen=True)
class PredictParams:
    """params.yaml ``predict``: splits (the stage's), window and stride (the displacement
    network's windows, frames; a window longer than its max_frames is cut to it),
    refine_iterations (extra re-sense + displacement rounds: the paper's "iterative"
    ablation; 0 = its default), seed (sensor sampling), chunk_frames (frames per initializer
    pass), threads, device (the networks': auto | cpu | cuda)."""

    splits: tuple[str, ...] = ("test", "val")
    window: int = 30
    stride: int = 15
    refine_iterations: int = 0
    seed: int = 0
    chunk_frames: int = 512
    threads: int = 1
    device: str = "auto"

    def __post_init__(self) -> None:
        check_device(self.device, "predict")


@dataclass(frozen=True)
class InferenceParams:
    """The ``predict`` and ``fit_mano`` sections."""

    predict: PredictParams = field(default_factory=PredictParams)
    fit: FitParams = field(default_factory=FitParams)


def inference_params(params: dict) -> InferenceParams:
    """InferenceParams from a params.yaml dict (its predict and fit_mano sections); missing
    sections take the defaults, unknown keys are errors."""
    return InferenceParams(
        predict=dataclass_params(PredictParams, params.get("predict", {}) or {}, "predict"),
        fit=dataclass_params(FitParams, params.get("fit_mano", {}) or {}, "fit_mano"))


def benchmark_given_shape(params: dict[str, Any], source: str = "params.yaml") -> bool:
    """``evaluate.given_shape`` (default true): whether the benchmark gives every method each
    held-out segment's true shape (GEARS's initializer reads it, every MANO fit holds it, the
    mean pose is built with it) -- read by the predict, fit_mano and fit_baseline stages."""
    value = section(params, "evaluate", source).get("given_shape", True)
    if not isinstance(value, bool):
        raise ParamsError(f"{source}: evaluate.given_shape must be true or false, got {value!r}")
    return value
