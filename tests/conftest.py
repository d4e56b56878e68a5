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
