"""The predictor of two model files (``gears predict`` and the ``predict`` stage): its sensor
settings taken from the files, the params and hand model checked against them."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from model.device import resolve_device
from model.inference_params import inference_params
from model.model_inputs import check_hand, check_params, sensor_settings
from model.model_io import ModelFileError, load_model
from model.predictor import GearsPredictor
from pipeline.data.sensor_cache import rest_cube_center
from pipeline.hand.layer import load_hand_model


def load_predictor(init_path: str | Path, disp_path: str | Path, hand_path: str | Path, params: Mapping,
                   params_source: str = "params.yaml", hand_source: str = "params.yaml: hand.model_path"
                   ) -> GearsPredictor:
    """The predictor of the initializer ``init_path`` and displacement network
    ``disp_path`` with the right-hand MANO-format file ``hand_path``, fed what the networks
    were trained on. ``params`` (a params.yaml dict, read from ``params_source``; may be
    empty) gives the ``predict`` and ``fit_mano`` sections; a key it sets that a model
    recorded (frames.fps, sensor.cube.*, sensor.sphere.radius / k, train_init.cube_points)
    must agree with the model, and the hand file (given by ``hand_source``) must be the
    one the networks were trained with: else a :class:`model.model_inputs.ModelSettingsError`
    naming both values. A missing model file is a :class:`ModelFileError` naming it. The
    networks are moved to ``predict.device``."""
    inference = inference_params(params)  # a bad predict / fit_mano section is reported first
    device = resolve_device(inference.predict.device, "predict", params_source)
    resolve_device(inference.fit.device, "fit_mano", params_source)
    saved = []
    for path in (Path(init_path), Path(disp_path)):
        if not path.is_file():
            raise ModelFileError(f"{path}: model file not found (train it with dvc repro, or pass --model DIR)")
        saved.append(load_model(path))
    init, disp = saved
    models = {str(init.path): init.inputs, str(disp.path): disp.inputs}
    check_hand(hand_path, hand_source, models)
    center_null = "center" in ((params.get("sensor") or {}).get("cube") or {}) and \
        params["sensor"]["cube"]["center"] is None
    check_params(params, params_source, models, rest_cube_center(hand_path) if center_null else None)
    settings = sensor_settings((str(init.path), init.inputs), (str(disp.path), disp.inputs))
    return GearsPredictor(init.net.to(device), disp.net.to(device), load_hand_model(hand_path), settings, inference)
