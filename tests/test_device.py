"""The ``device`` setting: auto | cpu | cuda, resolved in one place (model.device)."""

import pytest
import torch

from model.device import resolve_device
from model.inference_params import inference_params
from model.training import DispTrainParams, InitTrainParams, train_config
from pipeline.params import ParamsError, dataclass_params


def test_auto_is_cuda_only_when_torch_sees_one_and_cpu_is_cpu():
    assert resolve_device("auto", "train_init") == torch.device("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_device("cpu", "predict") == torch.device("cpu")
    assert train_config(InitTrainParams(device="cpu")).device == "cpu"


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_a_gpu_is_one_line_naming_the_setting():
    with pytest.raises(ParamsError) as err:
        train_config(DispTrainParams(device="cuda"))
    assert str(err.value).startswith("params.yaml: train_disp.device is cuda but torch sees no CUDA GPU")
    assert "\n" not in str(err.value)


def test_an_unknown_device_is_refused_with_the_file_and_key():
    with pytest.raises(ParamsError, match=r"^params.yaml: train_init.device must be one of auto, cpu, cuda, got 'gpu'$"):
        dataclass_params(InitTrainParams, {"device": "gpu"}, "train_init")
    with pytest.raises(ParamsError, match=r"fit_mano.device must be one of auto, cpu, cuda"):
        inference_params({"fit_mano": {"device": "tpu"}})
