"""Errors about the user's inputs, and running a command so they come out as one line.

Every bad-input error type of the project derives from :class:`UserError` and is raised with
a message naming the file or param and the problem; a command (a DVC stage or ``gears``)
prints it on one line and exits with status 2 instead of a traceback. An OS error about a
path the user gave (missing, a directory, not a directory, not readable) is treated the same.
Anything else is a bug and keeps its traceback.

This module imports nothing from the rest of the project, so any layer can use it.
"""

from __future__ import annotations

import gc
import sys
from typing import Callable, NoReturn

PATH_ERRORS = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)


class UserError(Exception):
    """Bad input: the message names the file or param and the problem."""


def error_line(exc: BaseException) -> str:
    """The one-line message of a user error (an OS error as ``path: reason``)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        message = f"{exc.filename}: {exc.strerror}"
    else:
        message = str(exc) or type(exc).__name__
    return " ".join(message.split())


def run_command(main: Callable[[], int], name: str) -> int:
    """``main()``'s exit status; a user error is printed as ``name: error: message`` on one
    line of stderr -> 2."""
    try:
        return main()
    except (UserError, *PATH_ERRORS) as exc:
        print(f"{name}: error: {error_line(exc)}", file=sys.stderr)
        return 2


def exit_process(status: int) -> NoReturn:
    """End a command's process (its ``__main__``) with exit ``status``, once its outputs are
    written and closed. The objects still alive are frozen first (:func:`gc.freeze`), so the
    interpreter's shutdown collections skip the hundreds of thousands that importing torch,
    open3d and trimesh created: about 1 s less per stage process on this project's 2-core
    machine (docs/experiments.md, 2026-12-21). Streams are flushed and atexit handlers run
    as with :func:`sys.exit`. Never call it in a process that goes on (a test calling
    ``main()``): frozen objects are never collected."""
    gc.freeze()
    sys.exit(status)
