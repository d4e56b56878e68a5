"""The left hand as the mirror image of the right (x -> -x).

With ``M = diag(-1, 1, 1)``: vertices and joints ``p -> M p``; rotations ``R -> M R M``,
i.e. axis-angle ``(x, y, z) -> (x, -y, -z)``; faces flip winding. The mirrored model fed
mirrored parameters gives exactly the mirror image of the right model's output. (This also
sidesteps the known sign bug in smplx's left-hand ``shapedirs``.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.geometry.mirror import MIRROR
from pipeline.hand.model_file import HandModelData

_AXIS_ANGLE_SIGN = np.array([1.0, -1.0, -1.0])


def mirror_hand_model(data: HandModelData) -> HandModelData:
    """Right-hand model -> left-hand model (or back: mirroring is an involution)."""
    s = MIRROR
    # pose feature entry (R - I)[r, c] of M R M picks up the sign s_r * s_c
    feature_sign = np.tile(np.outer(s, s).ravel(), data.posedirs.shape[-1] // 9)
    aa_sign = np.tile(_AXIS_ANGLE_SIGN, 15)
    return dataclasses.replace(
        data,
        v_template=data.v_template * s,
        faces=data.faces[:, ::-1].copy(),
        shapedirs=data.shapedirs * s[None, :, None],
        posedirs=data.posedirs * s[None, :, None] * feature_sign[None, None, :],
        joints=data.joints * s,
        hands_components=data.hands_components * aa_sign[None, :],
        hands_mean=data.hands_mean * aa_sign,
    )
