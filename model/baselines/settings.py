"""The Table 1 baselines' params: ``baseline_features.<method>`` holds the fields its
features depend on (its ``FEATURE_FIELDS``; read by stage ``baseline_features``, so a training
setting never re-runs the extraction), ``baselines.<method>`` every other ``Params`` field
(network, training, inference); ``baseline_features.workers`` the extraction's processes."""

from __future__ import annotations

from model.baselines import method_module
from model.baselines.common import METHODS
from pipeline.params import ParamsError, dataclass_params, section


def _method_section(params: dict, name: str, method: str, source: str) -> dict:
    cfg = section(params, name, source)
    if not isinstance(cfg.get(method), dict):
        raise ParamsError(f"{source}: {name}: missing section '{method}'")
    return cfg[method]


def method_params(params: dict, method: str, source: str = "params.yaml"):
    """The ``Params`` of ``method`` from ``baseline_features.<method>`` + ``baselines.<method>``
    (unknown keys, wrong types and a field in the wrong section refused, each naming its section)."""
    if method not in METHODS:
        raise ParamsError(f"{source}: unknown baseline {method!r}; expected one of {', '.join(METHODS)}")
    module = method_module(method)
    merged: dict = {}
    for name, is_feature in (("baseline_features", True), ("baselines", False)):
        cfg = _method_section(params, name, method, source)
        dataclass_params(module.Params, cfg, f"{name}.{method}", source)   # unknown keys, types
        wrong = sorted(k for k in cfg if (k in module.FEATURE_FIELDS) != is_feature)
        if wrong:
            other = "baselines" if is_feature else "baseline_features"
            raise ParamsError(f"{source}: {name}.{method}: {', '.join(wrong)} belong(s) in {other}.{method}")
        merged.update(cfg)
    return dataclass_params(module.Params, merged, f"baselines.{method}", source)


def extraction_workers(params: dict, source: str = "params.yaml") -> int:
    """``baseline_features.workers``: a positive integer."""
    workers = section(params, "baseline_features", source).get("workers")
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ParamsError(f"{source}: baseline_features.workers must be a positive integer, got {workers!r}")
    return workers
