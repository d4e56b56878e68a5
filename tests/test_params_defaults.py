"""One source of defaults: every params dataclass built from a params.yaml section has the
section's values as its defaults (or no default), and knows every key of its section."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from model.baselines import METHODS, method_module
from model.baselines.settings import method_params
from model.inference_params import FitParams, PredictParams
from model.size_benchmark import SizeBenchmarkParams
from model.init_joints import InitJointsParams
from model.training import DispTrainParams, InitTrainParams
from pipeline.data.frames import FrameParams
from pipeline.data.object_variants import ObjectVariantsParams
from pipeline.data.objects import ObjectsParams
from pipeline.data.sensor_cache import CubeParams, SphereParams
from pipeline.data.synth.mocap import MocapParams
from pipeline.data.synth.obman_seqs import ObmanSeqParams
from pipeline.data.synth.static import StaticGraspParams
from pipeline.hand.open_hand.build import OpenHandParams
from pipeline.parallel import ParallelParams
from pipeline.params import dataclass_params, load_params
from model.real_takes import RealMocapParams
from stages.evaluate import EvaluateParams
from stages.frames import STAGE_KEYS as FRAMES_STAGE_KEYS
from stages.real_benchmark import RealBenchmarkParams
from stages.render import RenderParams

ROOT = Path(__file__).resolve().parents[1]

# (params.yaml section, dotted for nested ones; the dataclass built from it)
PAIRS = [
    ("parallel", ParallelParams),
    ("hand_model", OpenHandParams),
    ("objects", ObjectsParams),
    ("object_variants", ObjectVariantsParams),
    ("raw_mocap", MocapParams),
    ("static_grasps", StaticGraspParams),
    ("obman_seqs", ObmanSeqParams),
    ("frames", FrameParams),
    ("sensor.cube", CubeParams),
    ("sensor.sphere", SphereParams),
    ("train_init", InitTrainParams),
    ("init_joints", InitJointsParams),
    ("train_disp", DispTrainParams),
    ("predict", PredictParams),
    ("fit_mano", FitParams),
    ("evaluate", EvaluateParams),
    ("render", RenderParams),
    ("real_mocap", RealMocapParams),
    ("real_benchmark", RealBenchmarkParams),
]
# keys of a section that its stage reads itself, outside the dataclass
STAGE_KEYS = {"frames": set(FRAMES_STAGE_KEYS)}
# fields with a default and no params.yaml key: settings the code fixes (init: keep the last epoch)
CODE_ONLY = {InitTrainParams: {"select_best"}}


def _section(path: str) -> dict:
    node = load_params(ROOT / "params.yaml")
    for part in path.split("."):
        node = node[part]
    return node


def _plain(value):
    return tuple(value) if isinstance(value, list) else value


@pytest.mark.parametrize("path, cls", PAIRS, ids=[p for p, _ in PAIRS])
def test_section_keys_are_fields(path, cls):
    fields = {f.name for f in dataclasses.fields(cls)}
    assert set(_section(path)) - STAGE_KEYS.get(path, set()) - fields == set()


@pytest.mark.parametrize("path, cls", PAIRS, ids=[p for p, _ in PAIRS])
def test_defaults_equal_params_yaml(path, cls):
    cfg = _section(path)
    for f in dataclasses.fields(cls):
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            assert f.name in cfg, f"{cls.__name__}.{f.name}: no default and no {path}.{f.name} in params.yaml"
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if f.name not in cfg:
            assert f.name in CODE_ONLY.get(cls, set()), f"{cls.__name__}.{f.name}: a default with no {path} key"
            continue
        assert default == _plain(cfg[f.name]), f"{cls.__name__}.{f.name} = {default!r}, params.yaml {path}: {cfg[f.name]!r}"


@pytest.mark.parametrize("path, cls", PAIRS, ids=[p for p, _ in PAIRS])
def test_params_yaml_section_builds_the_defaults(path, cls):
    """Built through dataclass_params (types checked), the section gives the default object."""
    cfg = {k: v for k, v in _section(path).items() if k not in STAGE_KEYS.get(path, set())}
    assert dataclass_params(cls, cfg, path) == cls()


def _dataclass_params_calls() -> list[tuple[str, str]]:
    """(file, first argument's name) of every dataclass_params call in the project's code."""
    calls = []
    for folder in ("pipeline", "model", "stages", "gears"):
        for file in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(file.read_text(), str(file))):
                if (isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None))
                        == "dataclass_params" and node.args):
                    calls.append((str(file.relative_to(ROOT)), ast.unparse(node.args[0])))
    return calls


@pytest.mark.parametrize("method", METHODS)
def test_baseline_defaults_equal_params_yaml(method):
    """A Table 1 method's Params: baseline_features.<method> holds exactly its feature fields,
    baselines.<method> the rest, every field is in one of them, and together they are the defaults."""
    params = load_params(ROOT / "params.yaml")
    module = method_module(method)
    fields = {f.name for f in dataclasses.fields(module.Params)}
    assert set(params["baseline_features"][method]) == set(module.FEATURE_FIELDS)
    assert set(params["baselines"][method]) == fields - set(module.FEATURE_FIELDS)
    assert method_params(params, method) == module.Params()


def test_size_benchmark_defaults_equal_params_yaml():
    """(Its ``large`` is a list of pairs, normalised by the dataclass itself, so it is built
    through dataclass_params rather than compared field by field.)"""
    cfg = _section("size_benchmark")
    assert set(cfg) == {f.name for f in dataclasses.fields(SizeBenchmarkParams)}
    assert dataclass_params(SizeBenchmarkParams, cfg, "size_benchmark") == SizeBenchmarkParams()


def test_every_dataclass_params_call_is_listed():
    calls = _dataclass_params_calls()
    assert len(calls) >= len(PAIRS)
    listed = {cls.__name__ for _, cls in PAIRS} | {"module.Params", "SizeBenchmarkParams"}   # both tested above
    assert [c for c in calls if c[1] not in listed] == []
