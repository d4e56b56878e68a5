"""MANO layer, safe model loading, kinematic tree, FK, analytic IK, the open hand model."""

from pipeline.hand.layer import HandModel, HandOutput, load_hand_model
from pipeline.hand.model_file import HandModelData, HandModelFileError, read_hand_model, write_hand_model

__all__ = ["HandModel", "HandOutput", "HandModelData", "HandModelFileError", "load_hand_model",
           "read_hand_model", "write_hand_model"]
