"""DVC stage `hand_model`: build the open MANO-format right hand.

Reads params.yaml `hand_model`; writes data/hand/open_hand_right.pkl (the model every later
stage loads through `hand.model_path` by default), plots/open_hand_right.png (a render
at rest and in poses) and metrics/hand_model.json (its measurements).
"""

from __future__ import annotations

import logging
from pathlib import Path

from pipeline.errors import exit_process
from pipeline.hand.model_file import write_hand_model
from pipeline.hand.open_hand.build import OpenHandParams, build_open_hand
from pipeline.hand.open_hand.export import hand_summary, render_hand
from pipeline.params import dataclass_params, section
from stages.stage import run_stage

OUT_DIR = Path("data/hand")
MODEL_FILE = OUT_DIR / "open_hand_right.pkl"
RENDER_FILE = Path("plots/open_hand_right.png")
METRICS_FILE = Path("metrics/hand_model.json")

log = logging.getLogger("stages.hand_model")


def run(params: dict, timings: dict) -> dict:
    cfg = dataclass_params(OpenHandParams, section(params, "hand_model"), "hand_model")
    data = build_open_hand(cfg)
    write_hand_model(data, MODEL_FILE)
    render_hand(data, RENDER_FILE)
    summary = hand_summary(data)
    log.info("wrote %s (%d vertices, hand length %.3f m, palm width %.3f m)",
             MODEL_FILE, summary["vertices"], summary["hand_length_m"], summary["palm_width_m"])
    return summary


def main() -> int:
    return run_stage("hand_model", run, METRICS_FILE)


if __name__ == "__main__":
    exit_process(main())
