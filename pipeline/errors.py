"""Errors about the user's inputs, and running a command so they come out as one line.

Every error type here is raised with a message naming the file and the problem; a command
(a DVC stage or `gears`) prints it on one line and exits with status 2 instead of a
traceback. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import sys
from typing import Callable


def user_errors() -> tuple[type[Exception], ...]:
    """The error types that describe bad input. The model's types are included only when
    torch is already loaded, so commands that do not need it start fast."""
    from pipeline.data.feature_cache import CacheError
    from pipeline.data.intercap import ModelRequiredError
    from pipeline.data.records import DataFormatError
    from pipeline.hand.model_file import HandModelFileError
    from pipeline.safe_pickle import UnsafePickleError

    errors: tuple[type[Exception], ...] = (HandModelFileError, UnsafePickleError, FileNotFoundError,
                                           DataFormatError, CacheError, ModelRequiredError)
    if "torch" in sys.modules:
        from model.fit_mano import FitInputError
        from model.model_io import ModelFileError
        from model.train import CheckpointError

        errors += (ModelFileError, FitInputError, CheckpointError)
    return errors


def run_command(main: Callable[[], int], name: str) -> int:
    """``main()``'s exit status; a user error is printed as ``name: error: message`` -> 2."""
    try:
        return main()
    except Exception as exc:
        if not isinstance(exc, user_errors()):
            raise
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
