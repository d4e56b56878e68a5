"""Reading ``params.yaml`` sections (the single source of settings for stages and CLI)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def load_params(path: str | Path = "params.yaml") -> dict[str, Any]:
    """The whole params file as a dict; a clear error names the file when it is bad."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise SystemExit(f"{path}: params file not found (run from the project root)") from None
    except yaml.YAMLError as exc:
        raise SystemExit(f"{path}: invalid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise SystemExit(f"{path}: expected a mapping of sections")
    return data


def section(params: dict[str, Any], name: str, source: str = "params.yaml") -> dict[str, Any]:
    """One section, or a clear error if it is missing."""
    if name not in params or not isinstance(params[name], dict):
        raise SystemExit(f"{source}: missing section '{name}'")
    return params[name]


def dataclass_params(cls, cfg: dict[str, Any], name: str, source: str = "params.yaml"):
    """Build the frozen params dataclass ``cls`` from a section; unknown keys are an error.
    Lists become tuples (the dataclasses are hashable)."""
    import dataclasses

    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise SystemExit(f"{source}: unknown key(s) in {name}: {', '.join(unknown)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})
