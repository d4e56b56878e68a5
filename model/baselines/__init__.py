"""The paper's Table 1 baselines (TOCH, ManipNet, GRIP), each a CPU-sized version of the
published design trained on our data with our protocol (facts: ../shared/BASELINES.md; the
contract every method module keeps: :mod:`model.baselines.common`)."""

from __future__ import annotations

import importlib
from types import ModuleType

METHODS = ("toch", "manipnet", "grip")


def method_module(method: str) -> ModuleType:
    """The module of one baseline (``model.baselines.<method>``)."""
    if method not in METHODS:
        raise ValueError(f"unknown baseline {method!r}; expected one of {', '.join(METHODS)}")
    return importlib.import_module(f"model.baselines.{method}")
