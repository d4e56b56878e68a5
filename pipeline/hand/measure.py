"""Anatomical measurements of a hand model at rest (metres)."""

from __future__ import annotations

import numpy as np


def hand_length(joints21: np.ndarray) -> float:
    """Wrist joint to middle fingertip, joints (21,3)."""
    return float(np.linalg.norm(joints21[18] - joints21[0]))


def palm_width(vertices: np.ndarray, weights: np.ndarray, joints21: np.ndarray) -> float:
    """Across the knuckles: the extent, along the line from the pinky's to the index
    finger's first joint, of the vertices skinned mostly to the wrist.
    vertices (V,3), weights (V,16), joints (21,3)."""
    line = joints21[1] - joints21[7]
    line = line / np.linalg.norm(line)
    proj = vertices[weights.argmax(1) == 0] @ line
    return float(proj.max() - proj.min())
