"""DVC stage `hand_model`: build the open MANO-format right hand.

Reads params.yaml `hand_model`; writes data/hand/open_hand_right.pkl (the model every later
stage loads through `hand.model_path` by default), plots/open_hand_right.png (a render
at rest and in poses) and metrics/hand_model.json (its measurements).
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

from pipeline.hand.model_file import write_hand_model
from pipeline.hand.open_hand.build import OpenHandParams, build_open_hand
from pipeline.hand.open_hand.export import hand_summary, render_hand, write_summary
from pipeline.params import dataclass_params, load_params, section
from pipeline.errors import run_command

OUT_DIR = Path("data/hand")
MODEL_FILE = OUT_DIR / "open_hand_right.pkl"
RENDER_FILE = Path("plots/open_hand_right.png")
METRICS_FILE = Path("metrics/hand_model.json")

log = logging.getLogger("stages.hand_model")


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    params = dataclass_params(OpenHandParams, section(load_params(), "hand_model"), "hand_model")
    start = time.perf_counter()
    data = build_open_hand(params)
    write_hand_model(data, MODEL_FILE)
    render_hand(data, RENDER_FILE)
    summary = hand_summary(data)
    write_summary(summary, METRICS_FILE)
    log.info("wrote %s (%d vertices, hand length %.3f m, palm width %.3f m) in %.1f s",
             MODEL_FILE, summary["vertices"], summary["hand_length_m"], summary["palm_width_m"],
             time.perf_counter() - start)
    return 0


if __name__ == "__main__":
    sys.exit(run_command(main, "stages.hand_model"))
