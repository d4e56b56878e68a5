"""Fingerprints of the user's real data roots, so a DVC stage that reads one re-runs when it changes.

A real GRAB / InterCap / ObMan / ShapeNet / mesh-folder root is named by a param
(``data.root``, ``obman_seqs.root``, ...), so it cannot be listed in ``dvc.yaml`` as a plain
dep: with the synthetic default the same param names a stage's own output. The
``data_sources`` stage (``always_changed``) writes one small JSON per consumer instead; the
stages that read a root depend on that JSON, and DVC re-runs them exactly when its bytes
change. A fingerprint lists every file under the root with its size and modification time
(nanoseconds): the same test DVC's own state database trusts before it re-hashes a file.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def tree_fingerprint(root: str | Path) -> dict:
    """{"path", "files", "bytes", "sha256"} of the regular files under ``root`` (a file or a folder).

    sha256 is over the sorted lines ``relative-path size mtime_ns``; a missing root raises
    FileNotFoundError naming it. Symlinks are followed (their targets' sizes and times count)."""
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"{root}: data root not found")
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
    digest = hashlib.sha256()
    total = 0
    for path in files:
        st = os.stat(path)
        total += st.st_size
        rel = path.name if path == root else path.relative_to(root).as_posix()
        digest.update(f"{rel}\t{st.st_size}\t{st.st_mtime_ns}\n".encode())
    return {"path": str(root), "files": len(files), "bytes": total, "sha256": digest.hexdigest()}


def source_fingerprints(source: str, roots: dict[str, str | Path | None], real_sources: tuple[str, ...]) -> dict:
    """What a consumer of ``source`` depends on: ``{"source": source}``, plus a
    :func:`tree_fingerprint` per named root (None roots skipped) when ``source`` is one of
    ``real_sources`` (for a synthetic source the roots are pipeline outputs, already deps)."""
    out: dict = {"source": source}
    if source in real_sources:
        out["roots"] = {key: tree_fingerprint(path) for key, path in roots.items() if path is not None}
    return out
