"""The project's import graph, read from the source (ast), and the code deps each DVC stage needs.

Every ``import`` and ``from ... import`` statement counts, at module level or inside a function
(the project imports heavy packages lazily), relative imports included. Only the project's own
packages (:data:`PACKAGES`) are followed; a package's ``__init__.py`` counts as imported with any
of its modules (Python runs it first).

Used by ``tests/test_layers.py`` (which package may import which) and ``tests/test_stage_deps.py``
(``dvc.yaml``'s deps equal each stage's import closure). To rewrite dvc.yaml's code deps after
moving code::

    python -m tests.import_graph --write    # prints the stages whose deps changed
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from functools import lru_cache
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "model", "stages", "gears")
STAGE_CMD = re.compile(r"^python -m (stages\.\w+)(?: [\w${}]+)?$")


def module_path(module: str, root: Path = ROOT) -> Path | None:
    """The file of dotted ``module`` under ``root`` (``a/b.py`` or ``a/b/__init__.py``), or None."""
    base = root.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def module_name(path: Path, root: Path = ROOT) -> str:
    """Dotted name of the project file ``path``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_project(module: str) -> bool:
    return module.split(".")[0] in PACKAGES


def imported_modules(path: Path, root: Path = ROOT) -> list[tuple[str, int]]:
    """(dotted module, line) for every project import in ``path``, any scope.

    ``from a.b import c`` yields ``a.b.c`` when that is a module (a submodule import) and
    ``a.b`` otherwise."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path, root) if path.name == "__init__.py" else module_name(path, root).rpartition(".")[0]
    found: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names if _is_project(alias.name)]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if not _is_project(base):
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.append((sub if module_path(sub, root) else base, node.lineno))
    return found


def _with_packages(module: str) -> list[str]:
    """``a.b.c`` -> [a, a.b, a.b.c]: importing a module runs its packages' ``__init__`` first."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


@lru_cache(maxsize=None)
def _direct(path: Path, root: Path) -> tuple[Path, ...]:
    files: list[Path] = []
    for module, _ in imported_modules(path, root):
        for name in _with_packages(module):
            file = module_path(name, root)
            if file is not None:
                files.append(file)
    return tuple(files)


def import_closure(module: str, root: Path = ROOT) -> set[Path]:
    """Every project file that running ``python -m module`` can import (itself included)."""
    start = module_path(module, root)
    if start is None:
        raise FileNotFoundError(f"no module {module} under {root}")
    todo = [module_path(name, root) for name in _with_packages(module)]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path is None or path in seen:
            continue
        seen.add(path)
        todo.extend(_direct(path, root))
    return seen


def code_files(root: Path = ROOT) -> list[Path]:
    """Every .py file of the project's packages."""
    return sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.py") if "__pycache__" not in p.parts)


def read_stages(root: Path = ROOT) -> dict:
    """dvc.yaml's ``stages`` mapping, each ``foreach`` stage expanded to ``name@item`` stages
    (``${item}`` substituted)."""
    out = {}
    for name, stage in yaml.safe_load((root / "dvc.yaml").read_text())["stages"].items():
        if "foreach" not in stage:
            out[name] = stage
            continue
        for item in stage["foreach"]:
            text = yaml.safe_dump(stage["do"]).replace("${item}", str(item))
            out[f"{name}@{item}"] = yaml.safe_load(text)
    return out


def stage_item(name: str) -> str | None:
    """The item of a ``name@item`` stage of :func:`read_stages`, or None for a plain stage."""
    return name.partition("@")[2] or None


def stage_module(stage: dict) -> str:
    """``stages.X`` of a stage whose cmd is ``python -m stages.X``."""
    match = STAGE_CMD.match(stage["cmd"].strip())
    if not match:
        raise ValueError(f"dvc.yaml: cmd {stage['cmd']!r} is not 'python -m stages.NAME'")
    return match.group(1)


def is_code_dep(dep: str) -> bool:
    """A dep inside one of the project's packages (code), as opposed to data or a model."""
    return dep.split("/")[0] in PACKAGES


def covered_code(deps: list[str], root: Path = ROOT) -> set[Path]:
    """The .py files that a stage's code deps (files or directories) cover."""
    files: set[Path] = set()
    for dep in deps:
        if not is_code_dep(dep):
            continue
        path = root / dep
        files |= set(p for p in path.rglob("*.py") if "__pycache__" not in p.parts) if path.is_dir() else {path}
    return files


def item_package(module: str, root: Path = ROOT) -> str | None:
    """The dotted package a ``foreach`` stage's module names in a module-level
    ``ITEM_PACKAGE = "..."``: each item of the stage runs the subpackage ``ITEM_PACKAGE.<item>``,
    imported by name at run time (so no import statement shows it). None when it names none."""
    tree = ast.parse(module_path(module, root).read_text())
    for node in tree.body:
        if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
                and any(isinstance(t, ast.Name) and t.id == "ITEM_PACKAGE" for t in node.targets)):
            return node.value.value
    return None


def stage_closure(module: str, item: str | None = None, root: Path = ROOT) -> set[Path]:
    """Every project file stage ``module`` can import when run for ``item`` (a ``foreach``
    stage's item, or None): its :func:`import_closure`, plus that of ``ITEM_PACKAGE.<item>``
    when the module names an :func:`item_package`."""
    files = import_closure(module, root)
    package = item_package(module, root)
    if package and item is not None:
        files |= import_closure(f"{package}.{item}", root)
    return files


def code_deps(module: str, root: Path = ROOT, items: list[str] | None = None) -> list[str]:
    """The code deps ``python -m module`` needs, sorted (stage module first): one file each, and
    for a ``foreach`` stage over ``items`` whose module names an :func:`item_package`, that
    package's ``<pkg>/${item}`` folder in place of each item's own files (the rest must be the
    same for every item, or the template could not list them)."""
    start = module_path(module, root).relative_to(root).as_posix()
    package = item_package(module, root) if items else None
    if package is None:
        rest = sorted(p.relative_to(root).as_posix() for p in import_closure(module, root))
    else:
        folder = package.replace(".", "/")
        shared = set()
        for item in items:
            own = root / folder / str(item)
            shared.add(frozenset(p for p in stage_closure(module, str(item), root) if own not in p.parents))
        if len(shared) != 1:
            raise ValueError(f"{module}: its items import different files outside {folder}/<item>; "
                             f"one foreach template cannot list them")
        rest = sorted([p.relative_to(root).as_posix() for p in shared.pop()] + [f"{folder}/${{item}}"])
    return [start] + [p for p in rest if p != start]


def write_code_deps(root: Path = ROOT) -> list[str]:
    """Rewrite dvc.yaml so each stage's code deps are exactly its import closure (data deps are kept,
    after the code). Returns the names of the stages whose deps changed."""
    doc = yaml.safe_load((root / "dvc.yaml").read_text())
    changed = []
    for name, stage in doc["stages"].items():
        items = stage.get("foreach")
        stage = stage.get("do", stage)   # a foreach stage: its template
        deps = stage.get("deps", [])
        new = code_deps(stage_module(stage), root, items) + [d for d in deps if not is_code_dep(d)]
        if new != deps:
            stage["deps"] = new
            changed.append(name)
    if changed:
        (root / "dvc.yaml").write_text(yaml.safe_dump(doc, sort_keys=False, width=100))
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="rewrite dvc.yaml's code deps")
    args = parser.parse_args(argv)
    if args.write:
        print("\n".join(write_code_deps()) or "dvc.yaml: code deps already match the imports")
        return 0
    for name, stage in read_stages().items():
        print(name, *sorted(p.relative_to(ROOT).as_posix() for p in stage_closure(stage_module(stage), stage_item(name))),
              sep="\n  ")
    return 0


if __name__ == "__main__":
    sys.exit(main())
