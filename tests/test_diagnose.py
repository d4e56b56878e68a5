"""`gears diagnose`: the interaction phases of a distance curve."""

from __future__ import annotations

import numpy as np

from gears.diagnose import interaction_phases


def test_phases_of_an_approach_grasp_and_release():
    d = np.array([0.10, 0.05, 0.021, 0.02, 0.01, 0.004, 0.0, 0.006, -0.001, 0.003, 0.01, 0.05])
    assert interaction_phases(d).tolist() == [
        "approach", "approach", "approach", "closing", "closing",
        "holding", "holding", "holding", "holding", "holding",   # a gap between held frames is holding
        "release", "release"]


def test_a_segment_that_never_holds_is_approach_and_closing():
    assert interaction_phases(np.array([0.03, 0.015, 0.006, 0.025])).tolist() == [
        "approach", "closing", "closing", "approach"]
