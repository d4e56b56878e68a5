"""DVC stage `real_mocap`: real GRAB captures as GRAB-format data -> data/real_mocap/.

The takes are the MyoDM reference motions the installed myosuite ships (``real_mocap.source:
myosuite``; or a folder of takes in that format, ``folder`` + ``real_mocap.root``): real GRAB
captures retargeted to the MyoHand, read in place (never copied into the project). Each take's
21 joints come from the MyoHand's forward kinematics (MuJoCo; the correspondence in
:mod:`pipeline.data.myodm.kinematics`), the project's hand is fitted to them with one shape per
take and repaired against the object (:mod:`model.real_takes`), and the result is written in
GRAB's layout (``grab/s_myo/*.npz``, ``tools/...``), which the frames code reads like any
GRAB tree. ``manifest.parquet`` holds one row per take (residuals, penetration before and
after the repair, contacts kept, the shape); metrics/real_mocap.json the totals.

A missing, corrupt or unreadable take stops the stage with one line naming it (exit 2);
with ``real_mocap.skip_bad`` it is reported in one line and left out. The output folder is
replaced whole, atomically.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import torch

from model.real_takes import RealMocapParams, TakeInput, convert_take, mesh_centre
from pipeline.atomic import atomic_dir, atomic_path
from pipeline.data.mesh_file import read_mesh
from pipeline.data.myodm.kinematics import load_myohand, myohand_joints, object_body_offset
from pipeline.data.myodm.takes import list_take_files, myodm_data_dir, myohand_model_xml, read_take
from pipeline.data.objects import MYOSUITE_ALIASES, myosuite_object_dir, read_index
from pipeline.data.records import DataFormatError
from pipeline.errors import UserError, exit_process
from pipeline.hand.layer import HandModel, load_hand_model
from pipeline.parallel import map_jobs, parallel_params
from pipeline.params import dataclass_params, hand_model_path, section
from stages.stage import run_stage

OBJECTS_DIR = Path("data/objects")
OUT_DIR = Path("data/real_mocap")
METRICS = Path("metrics/real_mocap.json")
EXTENT_TOL = 1e-4  # m: the library's mesh and the take's STL must have the same size
# objects whose myosuite mesh is another object's: its "stamp" is the doorknob mesh (docs/design.md, Data), so
# the two stamp takes hold an object the mesh does not show; they are left out, each with a line saying why
WRONG_MESH = {"stamp": "myosuite's stamp mesh is the doorknob's, not the stamp the person held"}
log = logging.getLogger("stages.real_mocap")
MANIFEST_COLUMNS = ["take", "object", "action", "split", "file", "frames_in", "fps_in", "frames"]   # of an empty manifest


class RealMocapError(UserError, ValueError):
    """The takes or the MyoHand model cannot be found, or a take's object is not in the library."""


@dataclass(frozen=True)
class _Convert:
    """A worker's job runner (picklable): the hand, the output root and the params."""

    hand: HandModel
    out_root: Path
    params: RealMocapParams

    def __call__(self, job: TakeInput) -> list[dict]:
        return [convert_take(self.hand, job, self.out_root, self.params)]


def _take_inputs(p: RealMocapParams) -> tuple[list[TakeInput], list[str]]:
    """Every readable take with its joints, body offset, library mesh and centre; the lines
    of the takes skipped (``skip_bad``) and of those left out (:data:`WRONG_MESH`)."""
    data_dir = myodm_data_dir() if p.source == "myosuite" else Path(str(p.root))
    model_xml = myohand_model_xml()
    if data_dir is None or model_xml is None:
        raise RealMocapError("real_mocap: myosuite is not installed (make setup installs it), so there are no "
                             "MyoDM takes or MyoHand model")
    stl_dir = myosuite_object_dir()
    model = load_myohand(model_xml.parent)
    offset = object_body_offset(model_xml)
    index = read_index(OBJECTS_DIR).set_index("name")
    jobs, skipped, excluded, centres, absent = [], [], [], {}, {}
    files = list_take_files(data_dir)
    if p.takes is not None:
        known = {f.stem.removeprefix("MyoHand_"): f for f in files}
        missing = sorted(set(p.takes) - set(known))
        if missing:
            raise RealMocapError(f"params.yaml: real_mocap.takes not in {data_dir}: {', '.join(missing)}")
        files = [known[t] for t in sorted(p.takes)]
    for path in files:
        try:
            take = read_take(path)
            if take.object_name in WRONG_MESH:
                excluded.append(f"{path.name}: left out: {WRONG_MESH[take.object_name]}")
                log.info("%s", excluded[-1])
                continue
            name = MYOSUITE_ALIASES.get(take.object_name, take.object_name)
            if name not in index.index:   # another object library (objects.source): the take has no mesh there
                absent.setdefault(name, []).append(path.name)
                continue
            mesh_file = OBJECTS_DIR / str(index.loc[name, "mesh"])
            if name not in centres:
                stl = stl_dir / take.object_name / f"{take.object_name}.stl"
                if not stl.is_file():
                    raise DataFormatError(f"{path}: the take's object mesh {stl} is missing")
                centres[name] = mesh_centre(read_mesh(stl, process=True).bounds, read_mesh(mesh_file).bounds,
                                            EXTENT_TOL, str(mesh_file))
        except DataFormatError as exc:
            if not p.skip_bad:
                raise
            skipped.append(str(exc).replace(f"{data_dir}/", ""))   # file names: the metrics are the same on every machine
            log.warning("skipping %s", exc)
            continue
        take = _renamed(take, name)
        jobs.append(TakeInput(take, myohand_joints(model, take.robot), offset, mesh_file, centres[name]))
    if absent:
        excluded.append(f"{sum(map(len, absent.values()))} take(s) left out: their objects are not in the object "
                        f"library {OBJECTS_DIR}: {', '.join(sorted(absent))}")
        log.info("%s", excluded[-1])
    if not jobs and not absent:
        raise RealMocapError(f"{data_dir}: no readable takes")
    return jobs, skipped, excluded


def _renamed(take, library_name: str):
    """The take under the library's name of its object (an alias of myosuite's, as ``coffeemug``
    is ``mug``)."""
    if take.object_name == library_name:
        return take
    return dataclasses.replace(take, name=f"{library_name}_{take.action}", object_name=library_name)


def _mean(rows: pd.DataFrame, key: str) -> float | None:
    """Frame-weighted mean of a per-take column (None without takes)."""
    if rows.empty:
        return None
    return round(float((rows[key] * rows["frames"]).sum() / rows["frames"].sum()), 3)


def summarize(rows: pd.DataFrame, skipped: list[str], excluded: list[str]) -> dict:
    """metrics/real_mocap.json: counts, the frame-weighted residuals and penetration before
    and after the repair, the contacts kept, the shape's spread."""
    if rows.empty:
        return {"takes": 0, "skipped": skipped, "left_out": excluded}
    out = {"takes": int(len(rows)), "per_split": {k: int(v) for k, v in rows["split"].value_counts().sort_index().items()},
           "frames": int(rows["frames"].sum()), "skipped": skipped, "left_out": excluded,
           "residual_mm": {"fit": _mean(rows, "residual_fit_mm"), "repaired": _mean(rows, "residual_repaired_mm")},
           "pd_mm": {"fit": _mean(rows, "pd_fit_mm"), "repaired": _mean(rows, "pd_repaired_mm")},
           "deepest_mm_median": {"fit": round(float(rows["deepest_fit_mm"].median()), 3),
                                 "repaired": round(float(rows["deepest_repaired_mm"].median()), 3)},
           "finger_contacts": int(rows["finger_contacts"].sum()),
           "contacts_kept_pct": round(100.0 * float(rows["contacts_kept"].sum()) / max(int(rows["finger_contacts"].sum()), 1), 2),
           "beta_mean": [round(float(rows[f"beta{i}"].mean()), 3) for i in range(3)],
           "beta_std": [round(float(rows[f"beta{i}"].std(ddof=0)), 3) for i in range(3)]}
    return out


def run(params: dict, timings: dict) -> dict:
    p = dataclass_params(RealMocapParams, section(params, "real_mocap"), "real_mocap")
    torch.set_num_threads(p.threads)
    hand_path = hand_model_path(params)
    hand = load_hand_model(hand_path)
    jobs, skipped, excluded = _take_inputs(p)
    with atomic_dir(OUT_DIR) as tmp:
        rows = map_jobs(_Convert(hand, tmp, p), jobs, p.workers, "real_mocap", "take", [1] * len(jobs),
                        torch_threads=p.threads, parallel=parallel_params(params))
        table = pd.DataFrame(rows, columns=MANIFEST_COLUMNS if not rows else None)
        table = table.sort_values("take").reset_index(drop=True)
        with atomic_path(tmp / "manifest.parquet") as out:
            table.to_parquet(out, index=False)
    if len(table):
        log.info("%d takes: residual %.2f -> %.2f mm, PD %.2f -> %.2f mm", len(table), _mean(table, "residual_fit_mm"),
                 _mean(table, "residual_repaired_mm"), _mean(table, "pd_fit_mm"), _mean(table, "pd_repaired_mm"))
    return summarize(table, skipped, excluded)


def main() -> int:
    return run_stage("real_mocap", run, METRICS)


if __name__ == "__main__":
    exit_process(main())
