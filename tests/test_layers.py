"""The layers are as the folders say, and the library's parts import each other in one direction.

From the bottom: ``pipeline`` (the library) < ``model`` (networks, training, fitting) <
``stages`` (one module per DVC stage) < ``gears`` (the command and its benchmarks). A package
imports only from its own layer and the ones below it. Inside ``pipeline`` the subpackages and
top-level modules (``pipeline.data``, ``pipeline.geometry``, ``pipeline.errors``, ...) form a
graph without cycles, and in every package the modules do. Every import counts: module-level and
inside functions, ``import x``, ``from x import y`` and relative imports (read by
:mod:`tests.import_graph`, the same scan that checks the DVC stages' deps).
"""

from __future__ import annotations

from pathlib import Path

from tests.import_graph import PACKAGES, ROOT, code_files, imported_modules, module_name

LAYERS = ("pipeline", "model", "stages", "gears")  # bottom to top


def project_imports(root: Path = ROOT) -> list[tuple[str, str, int, str]]:
    """(importing module, file relative to ``root``, line, imported project module) of every
    project import, any scope."""
    return [(module_name(path, root), path.relative_to(root).as_posix(), line, target)
            for path in code_files(root) for target, line in imported_modules(path, root)]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one node (each sorted):
    the sets of units that import each other, directly or around a loop. Empty: no cycles."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    nodes = sorted(set(graph) | {b for targets in graph.values() for b in targets})
    for node in nodes:
        if node not in index:
            visit(node)
    return sorted(found)


def unit_graph(package: str, depth: int | None,
               root: Path = ROOT) -> tuple[dict[str, set[str]], dict[tuple[str, str], list[str]]]:
    """Import graph between the units of ``package`` (module names cut to ``depth`` dotted
    parts; None: whole modules), and for each edge the ``file:line`` imports that make it."""
    graph: dict[str, set[str]] = {}
    where: dict[tuple[str, str], list[str]] = {}
    for src, file, line, target in project_imports(root):
        if not src.startswith(package + ".") or not target.startswith(package + "."):
            continue
        a, b = ".".join(src.split(".")[:depth]), ".".join(target.split(".")[:depth])
        if a != b:
            graph.setdefault(a, set()).add(b)
            if (w := f"{file}:{line} imports {target}") not in where.setdefault((a, b), []):
                where[(a, b)].append(w)
    return graph, where


def cycle_report(package: str, depth: int | None, root: Path = ROOT) -> str:
    """'' when ``package``'s units import each other without cycles, else each cycle and the imports in it."""
    graph, where = unit_graph(package, depth, root)
    lines = []
    for component in cycles(graph):
        lines.append("import cycle between " + ", ".join(component) + ":")
        lines += [f"  {w}" for a in component for b in component if (a, b) in where for w in where[(a, b)]]
    return "\n".join(lines)


def upward_imports(root: Path = ROOT) -> list[str]:
    """``file:line: layer imports module (layer L)`` for every import of a higher layer."""
    violations = []
    for src, file, line, target in project_imports(root):
        src_layer, target_layer = LAYERS.index(src.split(".")[0]), LAYERS.index(target.split(".")[0])
        if target_layer > src_layer:
            violations.append(f"{file}:{line}: {LAYERS[src_layer]} imports {target} (layer {LAYERS[target_layer]})")
    return violations


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_the_import_scan_sees_every_kind_of_import(tmp_path):
    empty = ("pipeline/__init__.py", "pipeline/errors.py", "pipeline/geometry/__init__.py",
             "pipeline/geometry/rotations.py", "model/__init__.py", "model/a.py", "stages/__init__.py",
             "stages/b.py", "gears/__init__.py", "gears/cli.py")
    _tree(tmp_path, {**dict.fromkeys(empty, ""),
                     "pipeline/sub/__init__.py": "from .mod import f\n",
                     "pipeline/sub/mod.py": "import numpy\n"
                                            "import model.a\n"
                                            "from stages import b\n"
                                            "from .. import errors\n"
                                            "from ..geometry.rotations import r\n"
                                            "def f():\n"
                                            "    from gears.cli import main\n"})
    assert project_imports(tmp_path) == [
        ("pipeline.sub", "pipeline/sub/__init__.py", 1, "pipeline.sub.mod"),
        ("pipeline.sub.mod", "pipeline/sub/mod.py", 2, "model.a"),
        ("pipeline.sub.mod", "pipeline/sub/mod.py", 3, "stages.b"),
        ("pipeline.sub.mod", "pipeline/sub/mod.py", 4, "pipeline.errors"),
        ("pipeline.sub.mod", "pipeline/sub/mod.py", 5, "pipeline.geometry.rotations"),
        ("pipeline.sub.mod", "pipeline/sub/mod.py", 7, "gears.cli")]


def test_cycles_are_found_whole():
    assert cycles({"a": {"b"}, "b": {"c"}}) == []
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": {"e"}, "e": {"d"}}) == [["a", "b", "c"], ["d", "e"]]


def test_the_layers_are_the_project_packages():
    assert set(LAYERS) == set(PACKAGES)


def test_the_checks_name_each_upward_import_and_cycle(tmp_path):
    root = _tree(tmp_path, {
        "pipeline/__init__.py": "", "pipeline/data/__init__.py": "", "pipeline/evaluation/__init__.py": "",
        "pipeline/data/synth.py": "from pipeline.evaluation.metrics import score\n",
        "pipeline/evaluation/metrics.py": "def score():\n    from ..data import synth\n",
        "pipeline/geometry.py": "import numpy\n",
        "model/__init__.py": "", "model/net.py": "from pipeline import geometry\n",
        "stages/__init__.py": "", "stages/train.py": "from model.net import Net\n",
        "gears/__init__.py": "", "gears/cli.py": "from stages import train\n",
        "model/bad.py": "import os\n\n\ndef f():\n    from stages.train import main\n"})
    assert upward_imports(root) == ["model/bad.py:5: model imports stages.train (layer stages)"]
    assert cycle_report("pipeline", 2, root) == (
        "import cycle between pipeline.data, pipeline.evaluation:\n"
        "  pipeline/data/synth.py:1 imports pipeline.evaluation.metrics\n"
        "  pipeline/evaluation/metrics.py:2 imports pipeline.data.synth")
    assert cycle_report("model", None, root) == ""


def test_each_layer_imports_only_itself_and_the_layers_below():
    violations = upward_imports()
    assert not violations, "upward imports:\n" + "\n".join(violations)


def test_pipeline_subpackages_import_each_other_without_cycles():
    report = cycle_report("pipeline", depth=2)
    assert not report, report


def test_modules_import_each_other_without_cycles():
    report = "\n".join(r for layer in LAYERS if (r := cycle_report(layer, depth=None)))
    assert not report, report
