"""DVC stage `data_sources` (always run): fingerprints of the real data roots the params name.

Writes data/sources/{mocap,objects,obman,real}.json (:mod:`pipeline.data.source_fingerprint`).
``raw_mocap`` and ``frames`` depend on mocap.json (``data.root`` and ``data.smplx_model_dir``
when ``data.source`` is grab or intercap), ``objects`` on objects.json (``objects.folder``
when ``objects.source`` is folder) and ``obman_seqs`` on obman.json (``obman_seqs.root`` and
``shapenet_root`` when ``obman_seqs.source`` is obman) and ``real_mocap`` on real.json
(``real_mocap.root`` when ``real_mocap.source`` is folder; with myosuite's own takes, the
installed myosuite's version, so another release re-runs it). With the synthetic defaults each
file holds only the source's name, and nothing downstream re-runs.
"""

from __future__ import annotations

import importlib.metadata
import json
from pathlib import Path

from pipeline.atomic import atomic_write_text
from pipeline.data.source_fingerprint import source_fingerprints
from pipeline.errors import exit_process
from pipeline.params import section
from stages.stage import run_stage

OUT_DIR = Path("data/sources")


def fingerprints(params: dict) -> dict[str, dict]:
    """{file stem: fingerprint} for the four consumers, from a params.yaml dict."""
    data, objects, obman = section(params, "data"), section(params, "objects"), section(params, "obman_seqs")
    real = params.get("real_mocap") or {}
    real_source = str(real.get("source", "myosuite"))
    real_print = source_fingerprints(real_source, {"root": real.get("root")}, ("folder",))
    if real_source == "myosuite":
        real_print["myosuite"] = _installed_version("myosuite")
    return {
        "mocap": source_fingerprints(str(data.get("source", "synthetic")),
                                     {"root": data.get("root"), "smplx_model_dir": data.get("smplx_model_dir")},
                                     ("grab", "intercap")),
        "objects": source_fingerprints(str(objects.get("source", "grab")), {"folder": objects.get("folder")},
                                       ("folder",)),
        "obman": source_fingerprints(str(obman.get("source", "synthetic")),
                                     {"root": obman.get("root"), "shapenet_root": obman.get("shapenet_root")},
                                     ("obman",)),
        "real": real_print,
    }


def _installed_version(package: str) -> str | None:
    """The installed version of ``package``, or None when it is not installed."""
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def run(params: dict, timings: dict) -> None:
    for name, value in fingerprints(params).items():   # DVC removed the old files (they are outs)
        atomic_write_text(OUT_DIR / f"{name}.json", json.dumps(value, indent=2, sort_keys=True) + "\n")


def main() -> int:
    return run_stage("data_sources", run)


if __name__ == "__main__":
    exit_process(main())
