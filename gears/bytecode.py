"""``make setup``'s bytecode: compile what the pipeline's processes import, and only that.

Where PYTHONDONTWRITEBYTECODE is set (this machine sets it), Python writes no bytecode, so a
module without its ``.pyc`` on disk is compiled again by every process that imports it: each
stage, each pool worker, each ``dvc`` call (docs/experiments.md, 12-20: a stage process paid
4-9 s for torch & co.). Compiling the whole virtual environment (uv's ``--compile-bytecode``:
19,000 files, ray, sympy, plotly's validators and the packages' own tests among them) took
90 of the 115 s of a fresh ``make setup`` on a 2-core machine (12-21); the pipeline's
processes import about a sixth of those files.

``python -m gears.bytecode`` imports every module of the project's packages (:data:`PACKAGES`),
the DVC commands and repository code the pipeline runs (:data:`TOOLS`) and the modules the
project imports only inside functions (:data:`LAZY`), with bytecode writing on for this
process only, so that exactly what they import is compiled, once, where Python looks for it.
A module imported later that is not among them (an optional backend, e.g. Ray) is compiled
by the process that imports it, as before.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import warnings
from typing import Iterable

PACKAGES = ("pipeline", "model", "stages", "gears")
# what `dvc repro`, `dvc exp run` and `dvc status` load (DVC imports most of it inside functions)
TOOLS = ("dvc.commands", "dvc.repo")
# imported inside the project's functions (so not by importing its modules) or by DVC on use
LAZY = ("dvc.cli", "dvc.utils.serialize", "ruamel.yaml", "matplotlib.pyplot", "pyarrow.parquet", "yaml",
        "smplx", "fcl", "open3d", "trimesh", "torch", "pandas", "pyarrow", "skimage")


def package_modules(package: str, strict: bool = True) -> list[str]:
    """``package`` and the names of all modules under it, imported as they are found (a
    subpackage's ``__path__`` is known only once it is imported). ``strict``: an ImportError
    propagates (the project's own modules); otherwise the module is skipped (a tool's modules
    for optional extras that are not installed)."""
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, package + ".", onerror=lambda _name: None):
        try:
            importlib.import_module(info.name)
        except ImportError:
            if strict:
                raise
            continue
        names.append(info.name)
    return names


def compile_imports(packages: Iterable[str] = PACKAGES, tools: Iterable[str] = TOOLS,
                    lazy: Iterable[str] = LAZY) -> int:
    """Import ``packages``' and ``tools``' modules and ``lazy`` with bytecode writing on (for
    this process); returns how many modules are loaded after."""
    sys.dont_write_bytecode = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # libraries' deprecation notices at import: not ours to act on
        for package in packages:
            package_modules(package)
        for package in tools:
            package_modules(package, strict=False)
        for name in lazy:
            importlib.import_module(name)
    return len(sys.modules)


def main() -> int:
    loaded = compile_imports()
    print(f"bytecode: {loaded} modules loaded, compiled where they had none")
    return 0


if __name__ == "__main__":
    sys.exit(main())
