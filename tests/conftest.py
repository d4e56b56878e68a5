"""Shared fixtures: the open hand is built once per test session."""

from __future__ import annotations

import pytest

from pipeline.hand.model_file import write_hand_model
from pipeline.hand.open_hand.build import build_open_hand


@pytest.fixture(scope="session")
def open_hand():
    """HandModelData of the open hand with default params."""
    return build_open_hand()


@pytest.fixture(scope="session")
def open_hand_path(open_hand, tmp_path_factory):
    """The open hand written as a MANO-format pickle named like the official file."""
    path = tmp_path_factory.mktemp("hand") / "MANO_RIGHT.pkl"
    write_hand_model(open_hand, path)
    return path


@pytest.fixture(scope="session")
def tiny_mocap(tmp_path_factory, open_hand_path):
    """A small synthetic GRAB-layout tree (2 primitives, left and right hands) and its library."""
    from pipeline.data.objects import primitive_objects, write_library
    from pipeline.data.synth.mocap import MocapParams, synthesize_mocap

    root = tmp_path_factory.mktemp("tiny_mocap")
    lib = root / "objects"
    write_library([o for o in primitive_objects() if o.name in ("cylinder_can", "box_flat")], lib, 2048, 0)
    params = MocapParams(sequences_per_train_object=2, left_fraction=0.5, workers=1, subjects=2)
    synthesize_mocap(lib, open_hand_path, root / "raw", params)
    return root / "raw"


@pytest.fixture
def one_torch_thread():
    """Tiny tensors: one torch thread is several times faster than two on a shared 2-core box."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
