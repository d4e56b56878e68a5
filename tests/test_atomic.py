"""Atomic writes: a failed or killed swap leaves the old or the new output, never neither."""

from __future__ import annotations

import os

import pytest

from pipeline import atomic
from pipeline.atomic import atomic_dir, atomic_write_text


def _tree(path):
    return {p.relative_to(path).as_posix(): p.read_text() for p in sorted(path.rglob("*")) if p.is_file()}


def test_a_failed_second_rename_puts_the_old_output_back(tmp_path, monkeypatch):
    out = tmp_path / "cube"
    with atomic_dir(out) as d:
        (d / "a.parquet").write_text("old")
    real_replace = os.replace
    calls = []

    def failing_second(src, dst):
        calls.append((src, dst))
        if len(calls) == 2:           # the new tree moving in
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", failing_second)
    with pytest.raises(OSError, match="disk full"):
        with atomic_dir(out) as d:
            (d / "a.parquet").write_text("new")
    monkeypatch.setattr(atomic.os, "replace", real_replace)
    assert len(calls) == 3            # parked, failed move-in, put back
    assert _tree(out) == {"a.parquet": "old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube"]   # no temporary left behind


def test_a_swap_killed_between_the_renames_is_restored_by_the_next_write(tmp_path, monkeypatch):
    out = tmp_path / "cube"
    with atomic_dir(out) as d:
        (d / "a.parquet").write_text("old")
    real_replace = os.replace

    class Killed(BaseException):      # like SIGKILL: nothing after the first rename runs
        pass

    def killed_after_first(src, dst):
        real_replace(src, dst)
        raise Killed

    monkeypatch.setattr(atomic.os, "replace", killed_after_first)
    with pytest.raises(Killed):
        with atomic_dir(out) as d:
            (d / "a.parquet").write_text("new")
    monkeypatch.setattr(atomic.os, "replace", real_replace)
    # the kill left the old tree parked: the next writer of the same output finds it first
    assert not out.exists()
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as d:
            raise RuntimeError("this run fails too")
    assert _tree(out) == {"a.parquet": "old"}
    with atomic_dir(out) as d:
        (d / "b.parquet").write_text("new")
    assert _tree(out) == {"b.parquet": "new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube"]


def test_atomic_write_text_replaces_only_its_file(tmp_path):
    (tmp_path / "other.txt").write_text("keep")
    atomic_write_text(tmp_path / "a.json", "1")
    atomic_write_text(tmp_path / "a.json", "2")
    assert _tree(tmp_path) == {"a.json": "2", "other.txt": "keep"}
