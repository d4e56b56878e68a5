"""What every DVC stage does around its own work: :func:`run_stage`.

A stage module defines ``run(params, timings) -> summary`` (its work, given the whole
params.yaml as a dict) and ``main()`` as ``return run_stage(name, run, METRICS)``. The helper

1. sets up logging (``stages.<name>: message`` lines) and glibc's allocator
   (:func:`pipeline.allocator.keep_freed_memory`);
2. reads params.yaml (:func:`pipeline.params.load_params`);
3. calls the body; a bad params.yaml or input (a :class:`pipeline.errors.UserError`, or a
   missing / unreadable path) is printed as one line ``stages.<name>: error: ...`` on
   stderr and the stage exits with status 2 (:func:`pipeline.errors.run_command`);
4. writes the body's summary to the stage's metrics file (when it has one): results only,
   never wall-clock time, so ``dvc metrics diff`` / ``dvc exp show`` show real changes;
5. writes the wall-clock time to ``timings/<name>.json`` (not a DVC output, git-ignored):
   ``stage``, ``seconds`` (the whole stage, params read included), ``finished_at`` (UTC,
   ISO 8601) and ``parts`` (the seconds the body put into ``timings``, e.g. per split).
"""

from __future__ import annotations

import json
import logging
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from pipeline.allocator import keep_freed_memory
from pipeline.atomic import atomic_write_text
from pipeline.errors import run_command
from pipeline.params import load_params

TIMINGS_DIR = Path("timings")

Body = Callable[[dict[str, Any], dict[str, float]], "dict[str, Any] | None"]


def run_stage(name: str, body: Body, metrics: str | Path | None = None) -> int:
    """Run DVC stage ``name`` (see the module docstring); returns the exit status (0, or 2
    for bad input). ``metrics``: the file the body's summary goes to (None: the stage has
    no metrics and its body returns None)."""
    return run_command(lambda: _run(name, body, None if metrics is None else Path(metrics)), f"stages.{name}")


def _run(name: str, body: Body, metrics: Path | None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    log = logging.getLogger(f"stages.{name}")
    start = time.perf_counter()
    keep_freed_memory()
    params = load_params()
    timings: dict[str, float] = {}
    summary = body(params, timings)
    if metrics is not None:
        if summary is None:
            raise TypeError(f"stage {name}: the body returned no summary for {metrics}")
        atomic_write_text(metrics, json.dumps(summary, indent=2) + "\n")
        log.info("%s", json.dumps(summary))
    seconds = time.perf_counter() - start
    write_timings(name, seconds, timings)
    log.info("finished in %.1f s", seconds)
    return 0


def write_timings(name: str, seconds: float, parts: dict[str, float]) -> Path:
    """``timings/<name>.json``, written atomically; returns its path."""
    path = TIMINGS_DIR / f"{name}.json"
    record = {"stage": name, "seconds": round(seconds, 1),
              "finished_at": datetime.now(timezone.utc).isoformat(timespec="seconds"), "parts": parts}
    atomic_write_text(path, json.dumps(record, indent=2) + "\n")
    return path
