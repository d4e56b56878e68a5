"""dvc.yaml's deps follow the code: each stage lists exactly the project files it imports.

The imports are read from the source (every scope, so lazy imports inside functions count;
tests/import_graph.py). A stage that imports a file its deps do not list would be called up to
date after that file changed; a listed file it never imports would re-run it for nothing. Fix a
failure with ``python -m tests.import_graph --write``.
"""

from __future__ import annotations

import os

import pytest

from pipeline.data.source_fingerprint import source_fingerprints, tree_fingerprint
from tests.import_graph import (ROOT, code_deps, covered_code, import_closure, imported_modules, read_stages,
                                stage_closure, stage_item, stage_module)

STAGES = read_stages()


@pytest.mark.parametrize("name", sorted(STAGES))
def test_a_stages_code_deps_are_exactly_what_it_imports(name):
    stage = STAGES[name]
    imported = stage_closure(stage_module(stage), stage_item(name))
    listed = covered_code(stage.get("deps", []))
    missing = sorted(p.relative_to(ROOT).as_posix() for p in imported - listed)
    extra = sorted(p.relative_to(ROOT).as_posix() for p in listed - imported)
    assert not missing, f"{name}: imports files its deps do not list: {missing}"
    assert not extra, f"{name}: lists files it never imports: {extra}"


def test_the_import_reader_sees_lazy_relative_and_submodule_imports(tmp_path):
    pkg = tmp_path / "pipeline" / "sub"
    pkg.mkdir(parents=True)
    (tmp_path / "pipeline" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from . import b\n    from .c import thing\n    import numpy\n")
    (pkg / "b.py").write_text("from pipeline.sub import d\n")
    (pkg / "c.py").write_text("thing = 1\n")
    (pkg / "d.py").write_text("")
    (pkg / "unused.py").write_text("")
    assert [m for m, _ in imported_modules(pkg / "a.py", tmp_path)] == ["pipeline.sub.b", "pipeline.sub.c"]
    closure = {p.relative_to(tmp_path).as_posix() for p in import_closure("pipeline.sub.a", tmp_path)}
    assert closure == {"pipeline/__init__.py", "pipeline/sub/__init__.py", "pipeline/sub/a.py", "pipeline/sub/b.py",
                       "pipeline/sub/c.py", "pipeline/sub/d.py"}
    assert code_deps("pipeline.sub.a", tmp_path)[0] == "pipeline/sub/a.py"


def _item_tree(root, b_imports):
    for name, text in {"stages/__init__.py": "", "stages/s.py": 'from model import common\nITEM_PACKAGE = "model.m"\n',
                       "model/__init__.py": "", "model/common.py": "", "model/shared.py": "", "model/extra.py": "",
                       "model/m/__init__.py": "", "model/m/a/__init__.py": "from model import shared\nfrom . import net\n",
                       "model/m/a/net.py": "", "model/m/b/__init__.py": b_imports}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_a_foreach_stage_lists_its_items_package_as_one_folder(tmp_path):
    """A stage whose items name subpackages (ITEM_PACKAGE) depends on its own item's package only,
    as the folder ``<pkg>/${item}``, and on the files every item's package shares."""
    root = _item_tree(tmp_path / "same", "from model import shared\n")
    rel = lambda files: {p.relative_to(root).as_posix() for p in files}
    assert rel(stage_closure("stages.s", "a", root)) == {
        "stages/__init__.py", "stages/s.py", "model/__init__.py", "model/common.py", "model/shared.py",
        "model/m/__init__.py", "model/m/a/__init__.py", "model/m/a/net.py"}
    assert rel(stage_closure("stages.s", None, root)) == {"stages/__init__.py", "stages/s.py", "model/__init__.py",
                                                          "model/common.py"}
    assert code_deps("stages.s", root, ["a", "b"]) == [
        "stages/s.py", "model/__init__.py", "model/common.py", "model/m/${item}", "model/m/__init__.py",
        "model/shared.py", "stages/__init__.py"]
    assert covered_code(["model/m/a"], root) == {root / "model/m/a/__init__.py", root / "model/m/a/net.py"}
    # an item importing a shared file the others do not: no one template fits both
    other = _item_tree(tmp_path / "other", "from model import shared\nimport model.extra\n")
    with pytest.raises(ValueError, match="items import different files"):
        code_deps("stages.s", other, ["a", "b"])


# the stages that read a real data root named by a param, and the fingerprint each depends on
ROOT_READERS = {"raw_mocap": "data/sources/mocap.json", "frames": "data/sources/mocap.json",
                "objects": "data/sources/objects.json", "obman_seqs": "data/sources/obman.json"}


def test_stages_reading_a_real_data_root_depend_on_its_fingerprint():
    assert STAGES["data_sources"].get("always_changed") is True
    assert STAGES["data_sources"]["outs"] == ["data/sources"]
    for name, fingerprint in ROOT_READERS.items():
        assert fingerprint in STAGES[name]["deps"], name


def test_a_fingerprint_changes_exactly_when_a_file_under_the_root_changes(tmp_path):
    root = tmp_path / "GRAB"
    (root / "grab" / "s1").mkdir(parents=True)
    seq = root / "grab" / "s1" / "mug_pass_1.npz"
    seq.write_bytes(b"12345")
    first = tree_fingerprint(root)
    assert first["files"] == 1 and first["bytes"] == 5
    assert tree_fingerprint(root) == first                      # nothing changed: same bytes downstream
    seq.write_bytes(b"54321")
    st = seq.stat()
    os.utime(seq, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    edited = tree_fingerprint(root)
    assert edited["sha256"] != first["sha256"] and edited["bytes"] == 5
    (root / "grab" / "s1" / "apple_eat_1.npz").write_bytes(b"1")
    assert tree_fingerprint(root)["files"] == 2
    with pytest.raises(FileNotFoundError, match="GRAB_missing"):
        tree_fingerprint(tmp_path / "GRAB_missing")


def test_a_synthetic_source_fingerprints_nothing(tmp_path):
    assert source_fingerprints("synthetic", {"root": "data/raw_mocap"}, ("grab",)) == {"source": "synthetic"}
    (tmp_path / "x").write_text("1")
    out = source_fingerprints("grab", {"root": tmp_path, "smplx_model_dir": None}, ("grab",))
    assert set(out["roots"]) == {"root"} and out["roots"]["root"]["files"] == 1
