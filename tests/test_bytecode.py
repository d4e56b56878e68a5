"""gears.bytecode (make setup): it writes the bytecode of what it imports, even where
PYTHONDONTWRITEBYTECODE is set, and only of that."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FILES = {
    "fakepkg/__init__.py": "",
    "fakepkg/a.py": "VALUE = 1\n",
    "fakepkg/sub/__init__.py": "",
    "fakepkg/sub/b.py": "def f():\n    import fakelazy\n    return fakelazy.X\n",
    "faketool/__init__.py": "",
    "faketool/ok.py": "import fakedep\n",
    "faketool/extra.py": "import not_installed_anywhere\n",
    "fakedep.py": "",
    "fakelazy.py": "X = 2\n",
    "fakeother.py": "",
}


def _tree(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    for name, text in FILES.items():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_text(text)
    return src


def _compile(src: Path, prefix: Path, packages: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPYCACHEPREFIX": str(prefix),
           "PYTHONPATH": os.pathsep.join([str(src), str(ROOT)])}
    code = (f"from gears.bytecode import compile_imports; "
            f"compile_imports({packages!r}, ['faketool'], ['fakelazy'])")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)


def _compiled(prefix: Path, src: Path) -> set[str]:
    """The source files (relative to ``src``) that have bytecode under the cache ``prefix``."""
    mirror = prefix / src.relative_to(src.anchor)
    out = set()
    for pyc in mirror.rglob("*.pyc"):
        stem = pyc.name.split(".")[0]
        out.add(str((pyc.parent.relative_to(mirror) / f"{stem}.py").as_posix()))
    return out


def test_writes_the_bytecode_of_what_it_imports_despite_the_variable(tmp_path):
    src = _tree(tmp_path)
    prefix = tmp_path / "prefix"
    result = _compile(src, prefix, ["fakepkg"])
    assert result.returncode == 0, result.stderr
    compiled = _compiled(prefix, src)
    # every module of the package, a tool's importable modules and what they import, the lazy names
    assert {"fakepkg/__init__.py", "fakepkg/a.py", "fakepkg/sub/__init__.py", "fakepkg/sub/b.py",
            "faketool/__init__.py", "faketool/ok.py", "fakedep.py", "fakelazy.py"} <= compiled
    # a tool's module for a missing extra (faketool/extra.py) did not stop it (exit 0 above); a
    # module nothing imports is not compiled
    assert "fakeother.py" not in compiled


def test_a_project_module_that_fails_to_import_fails_the_setup(tmp_path):
    src = _tree(tmp_path)
    (src / "fakepkg" / "broken.py").write_text("import not_installed_anywhere\n")
    result = _compile(src, tmp_path / "prefix", ["fakepkg"])
    assert result.returncode != 0
    assert "not_installed_anywhere" in result.stderr


@pytest.mark.parametrize("package", ["pipeline", "model", "stages", "gears"])
def test_the_project_packages_are_walked_whole(package):
    from gears.bytecode import package_modules

    names = set(package_modules(package))
    files = {p for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts}
    expected = {".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__") for p in files}
    assert names == expected
