"""The start-up of a DVC ``foreach`` stage (``python -m stages.NAME ITEM``, one stage per item):
:func:`run_stage` checks the one command-line argument, then runs the body as
:func:`stages.stage.run_stage` does for ``NAME@ITEM`` (its error lines, metrics and timings
named after the item)."""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.errors import UserError, run_command
from stages import stage


class StageArgumentError(UserError):
    """A ``foreach`` stage called without one of its items."""


def run_stage(name: str, body, metrics: str | Path | None, items: tuple[str, ...]) -> int:
    """Run the ``foreach`` stage ``name`` for the item given on the command line (one of
    ``items``; anything else is one line on stderr and exit 2): ``body(params, timings,
    item)`` through :func:`stages.stage.run_stage` as stage ``NAME@ITEM``, its summary to
    ``metrics`` with ``{item}`` replaced by the item."""
    def start() -> int:
        args = sys.argv[1:]
        if len(args) != 1 or args[0] not in items:
            raise StageArgumentError(f"usage: python -m stages.{name} ITEM (one of {', '.join(items)}), "
                                     f"got {' '.join(args) or 'nothing'}")
        item = args[0]
        return stage.run_stage(f"{name}@{item}", lambda params, timings: body(params, timings, item),
                               None if metrics is None else Path(str(metrics).replace("{item}", item)))
    return run_command(start, f"stages.{name}")
