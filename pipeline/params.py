"""Reading ``params.yaml`` sections (the single source of settings for stages and CLI)."""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from pipeline.errors import UserError


class ParamsError(UserError, ValueError):
    """A params file that is missing, not YAML, lacks a section, or has an unknown key or a
    value of the wrong type."""


def load_params(path: str | Path = "params.yaml") -> dict[str, Any]:
    """The whole params file as a dict; a clear error names the file when it is bad."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ParamsError(f"{path}: params file not found (run from the project root)") from None
    except OSError as exc:
        raise ParamsError(f"{path}: cannot read the params file ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise ParamsError(f"{path}: invalid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ParamsError(f"{path}: expected a mapping of sections")
    return data


def section(params: dict[str, Any], name: str, source: str = "params.yaml") -> dict[str, Any]:
    """One section, or a clear error if it is missing."""
    if name not in params or not isinstance(params[name], dict):
        raise ParamsError(f"{source}: missing section '{name}'")
    return params[name]


def hand_model_path(params: dict[str, Any], source: str = "params.yaml") -> str:
    """``hand.model_path`` (the MANO-format hand every stage loads), or a clear error if it is unset."""
    path = section(params, "hand", source).get("model_path")
    if not isinstance(path, str) or not path:
        raise ParamsError(f"{source}: hand.model_path must name the MANO-format hand model file, got {path!r}")
    return path


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` (as read from YAML) fits the annotation ``hint``; annotations other
    than the plain kinds below (bool, int, float, str, None, tuples, unions of them) pass."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, a) for a in args)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            return False
        items = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
        return len(items) == len(value) and all(_fits(v, a) for v, a in zip(value, items))
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    return True


def _describe(hint: Any) -> str:
    """What :func:`_fits` accepts for ``hint``, in words."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0])} items"
        return f"a list of {len(args)} items ({', '.join(_describe(a) for a in args)})"
    names = {type(None): "null", bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    return names.get(hint, str(hint))


def dataclass_params(cls, cfg: dict[str, Any], name: str, source: str = "params.yaml"):
    """Build the frozen params dataclass ``cls`` from a section; unknown keys, values of the
    wrong type (by the field's annotation) and values the dataclass rejects are errors.
    Lists become tuples (the dataclasses are hashable)."""
    if not isinstance(cfg, dict):
        raise ParamsError(f"{source}: {name} must be a mapping, got {cfg!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise ParamsError(f"{source}: unknown key(s) in {name}: {', '.join(unknown)}")
    hints = typing.get_type_hints(cls)
    for key, value in cfg.items():
        if not _fits(value, hints.get(key, Any)):
            raise ParamsError(f"{source}: {name}.{key} must be {_describe(hints[key])}, got {value!r}")
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})
    except (TypeError, ValueError) as exc:
        problem = str(exc) if str(exc).startswith(f"{name}.") else f"{name}: {exc}"
        raise ParamsError(f"{source}: {problem}") from None
