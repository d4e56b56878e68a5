"""The `gears` command."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import NoReturn

from pipeline.allocator import keep_freed_memory
from pipeline.atomic import atomic_path, atomic_write_text
from pipeline.data.records import DataFormatError
from pipeline.errors import UserError, exit_process, run_command

DEFAULT_HAND = "data/hand/open_hand_right.pkl"


def _hand_data(model: str | None):
    from pipeline.hand.model_file import read_hand_model
    from pipeline.hand.open_hand.build import build_open_hand

    return read_hand_model(model) if model else build_open_hand()


def cmd_hand_export(args: argparse.Namespace) -> int:
    from pipeline.hand.model_file import write_hand_model

    out = Path(args.out)
    if out.suffix.lower() != ".pkl":
        raise UserError(f"{out}: the hand model is written as a MANO-format .pkl")
    write_hand_model(_hand_data(None), out)
    print(f"wrote {out}")
    return 0


def cmd_hand_render(args: argparse.Namespace) -> int:
    from pipeline.hand.open_hand.export import render_hand

    out = render_hand(_hand_data(args.model), args.out)
    print(f"wrote {out}")
    return 0


def cmd_hand_info(args: argparse.Namespace) -> int:
    import json

    from pipeline.hand.open_hand.export import hand_summary

    print(json.dumps(hand_summary(_hand_data(args.model)), indent=2))
    return 0


def cmd_data_synth(args: argparse.Namespace) -> int:
    from pipeline.data.objects import folder_objects, write_library
    from pipeline.data.synth.mocap import MocapParams, synthesize_mocap
    from pipeline.hand.open_hand.build import build_open_hand
    from pipeline.hand.model_file import write_hand_model

    out = Path(args.out)
    library = out / "objects"
    write_library(folder_objects(args.objects), library, sample_points=8192, seed=args.seed)
    hand = args.hand
    if hand is None:
        hand = write_hand_model(build_open_hand(), out / "hand" / "open_hand_right.pkl")
    rows = synthesize_mocap(library, hand, out, MocapParams(
        seed=args.seed, sequences_per_train_object=args.sequences, sequences_per_heldout_object=args.sequences,
        workers=args.workers))
    print(f"wrote {int(rows['written'].sum())} of {len(rows)} sequences to {out / 'grab'}")
    return 0


def cmd_data_show(args: argparse.Namespace) -> int:
    from pipeline.data.synth.show import grasp_panels, obman_sequence_strip, sequence_panels
    from pipeline.hand.render import render_meshes

    if args.obman_seq:
        strip = obman_sequence_strip(Path(args.obman_seq), Path(args.hand), index=args.index, frames=args.frames)
        render_meshes(strip, args.out, views=((30.0, -60.0),), shared_box=True)
        print(f"wrote {args.out} ({len(strip)} frames of {strip[0][0].rsplit(' ', 1)[0]})")
        return 0
    panels = []
    if Path(args.grasps).is_dir():
        panels += grasp_panels(Path(args.grasps), Path(args.hand), args.count)
    if Path(args.mocap).is_dir():
        panels += sequence_panels(Path(args.mocap), Path(args.hand), sequences=2, frames=args.count)
    if not panels:
        raise UserError(f"nothing to show in {args.grasps} or {args.mocap}")
    rows = [panels[i:i + args.count] for i in range(0, len(panels), args.count)]
    out = Path(args.out)
    for r, row in enumerate(rows):
        target = out if len(rows) == 1 else out.with_name(f"{out.stem}_{r}{out.suffix}")
        render_meshes(row, target, views=((30.0, -60.0),))
        print(f"wrote {target}")
    return 0


def cmd_bench_sensors(args: argparse.Namespace) -> int:
    from gears.bench.sensors import epoch_read_memory, run_sensor_bench

    figures = run_sensor_bench(args.frames_dir, args.cube_dir, args.model, frames=args.frames,
                               reference_frames=args.reference_frames)
    print(f"cube + sphere extraction on {figures['frames']} frames "
          f"(reference on {figures['reference_frames']} of them, one process each):")
    print(f"  ours (KD-tree, indices)       {figures['ours_frames_per_s']:10.1f} frames/s")
    print(f"  ours + rebuilt coordinates    {figures['ours_with_rebuild_frames_per_s']:10.1f} frames/s")
    print(f"  published way (slice/sample)  {figures['reference_frames_per_s']:10.1f} frames/s")
    print(f"  speed-up                      {figures['speedup']:10.1f} x  ({figures['speedup_with_rebuild']} x with rebuild)")
    print(f"cache bytes per frame: cube {figures['cube_bytes_per_frame']:.0f} + sphere "
          f"{figures['sphere_bytes_per_frame']:.0f} = {figures['cache_bytes_per_frame']:.0f} "
          f"(published float32 arrays: {figures['reference_bytes_per_frame']}; {figures['bytes_ratio']} x smaller)")
    if not args.skip_epoch:
        mem = epoch_read_memory(args.frames_dir, args.cube_dir)
        print(f"training-epoch read: {mem['windows']} windows in {mem['seconds']} s ({mem['windows_per_s']}/s), "
              f"peak traced memory {mem['peak_traced_mb']} MB + Arrow pool {mem['arrow_pool_peak_mb']} MB "
              f"(the same data as float32 arrays: {mem['dataset_as_float32_mb']} MB)")
    if args.json:
        atomic_write_text(args.json, json.dumps(figures, indent=2) + "\n")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from pipeline.atomic import atomic_path, atomic_write_text
    from pipeline.data.mesh_file import read_mesh
    from pipeline.data.user_files import read_hand_sequence, read_trajectory
    from pipeline.evaluation.metrics import CIOU_FRAME_SET, evaluate_sequence
    from pipeline.hand.model_file import read_hand_model

    pred_v, pred_j, pred_f = read_hand_sequence(args.pred)
    gt_v, gt_j, gt_f = read_hand_sequence(args.gt, frames=len(pred_v), vertices=pred_v.shape[1])
    rot, transl = read_trajectory(args.trajectory, len(pred_v))
    mesh = read_mesh(args.object)
    faces = pred_f if pred_f is not None else gt_f
    if faces is None:
        faces = read_hand_model(args.model).faces
    if faces.max() >= pred_v.shape[1]:
        raise DataFormatError(f"{args.pred}: hand faces index vertex {faces.max()}, the hand has {pred_v.shape[1]}")
    if not args.iv_pitch > 0:
        raise UserError(f"--iv-pitch must be positive, got {args.iv_pitch}")
    res = evaluate_sequence(pred_v, gt_v, pred_j, gt_j, faces, mesh, rot, transl, iv_pitch=args.iv_pitch)

    def plain(value):
        if isinstance(value, np.ndarray):
            return [None if isinstance(x, float) and np.isnan(x) else x for x in value.tolist()]
        return None if isinstance(value, float) and np.isnan(value) else value

    out = {"pred": str(args.pred), "gt": str(args.gt), "object": str(args.object), "iv_pitch_m": args.iv_pitch,
           "ciou_frame_set": CIOU_FRAME_SET}
    out.update({k: plain(v) for k, v in res.items()})
    atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")
    print(f"MPJPE {res['mpjpe_mm']:.2f} mm (20 predicted joints: {res['mpjpe20_mm']:.2f} mm)  "
          f"PD {res['pd_mm']:.2f} mm  IV {res['iv_cm3']:.3f} cm3  C-IoU {res['ciou_pct']:.1f} % "
          f"(over the {res['ciou_frames']} {CIOU_FRAME_SET})  ({res['frames']} frames) -> {args.json}")
    return 0


def cmd_bench_metrics(args: argparse.Namespace) -> int:
    from gears.bench.metrics import run_metric_benchmark

    run_metric_benchmark(args.model, frames=args.frames, iv_pitch=args.iv_pitch)
    if args.against:
        from gears.bench.metrics import compare_with_revision

        compare_with_revision(args.against, args.model, frames=args.frames, iv_pitch=args.iv_pitch)
    return 0


def _read_params(params_file: str | None) -> tuple[dict, str]:
    """(params dict, its source) of ``params_file``, else of ./params.yaml when present, else
    ({}, ""): the model files' own settings and the predict / fit_mano defaults."""
    from pipeline.params import load_params

    params_file = params_file or ("params.yaml" if Path("params.yaml").is_file() else None)
    return (load_params(params_file), str(params_file)) if params_file else ({}, "")


def _hand_path(flag: str | None, params: dict, source: str) -> tuple[str, str]:
    """(hand model path, what gave it): ``--hand``, else the params' hand.model_path, else
    the open hand's default path."""
    if flag:
        return flag, "--hand"
    given = (params.get("hand") or {}).get("model_path")
    if given:
        return str(given), f"{source}: hand.model_path"
    return DEFAULT_HAND, "the default --hand"


def _predict_jobs(args: argparse.Namespace) -> list[tuple[Path, Path, Path]]:
    """(trajectory file, object mesh, output directory) of each prediction asked for:
    ``--trajectory`` one; ``--trajectories DIR`` each ``DIR/*.npz`` into ``--out/<stem>/``,
    with ``--object`` one mesh for all or a folder holding ``<stem>.ply|.obj|.stl`` for each."""
    if (args.trajectory is None) == (args.trajectories is None):
        raise UserError("gears predict: give --trajectory FILE or --trajectories DIR (one of them)")
    obj, out = Path(args.object), Path(args.out)
    if args.trajectory is not None:
        return [(Path(args.trajectory), obj, out)]
    folder = Path(args.trajectories)
    if not folder.is_dir():
        raise UserError(f"{folder}: not a folder of trajectories")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise UserError(f"{folder}: holds no trajectory .npz files")
    jobs = []
    for f in files:
        mesh = obj
        if obj.is_dir():
            found = [obj / f"{f.stem}{ext}" for ext in (".ply", ".obj", ".stl") if (obj / f"{f.stem}{ext}").is_file()]
            if not found:
                raise UserError(f"{obj}: no mesh for trajectory {f.name} (expected {f.stem}.ply, .obj or .stl)")
            mesh = found[0]
        jobs.append((f, mesh, out / f.stem))
    return jobs


def cmd_predict(args: argparse.Namespace) -> int:
    import torch
    from tqdm import tqdm

    from model.clips import clip_from_prediction, clip_video
    from model.predict_io import check_output_dir, write_prediction
    from model.trained_predictor import load_predictor
    from model.trajectory import read_trajectory_file
    from pipeline.data.mesh_file import read_mesh

    jobs = _predict_jobs(args)
    for _, _, out in jobs:
        check_output_dir(out)
    params, source = _read_params(args.params)
    hand, hand_source = _hand_path(args.hand, params, source)
    torch.set_num_threads(args.threads)
    model = Path(args.model)
    predictor = load_predictor(model / "init.pt", model / "disp.pt", hand, params, source, hand_source)
    for traj_path, mesh_path, out in tqdm(jobs, desc="predict", unit="trajectory", disable=len(jobs) == 1):
        traj = read_trajectory_file(traj_path, args.side)
        mesh = read_mesh(mesh_path)
        pred = predictor.predict(traj, mesh, name=mesh_path.stem)
        path = write_prediction(pred, out, traj, mesh, mesh_path.stem, meshes=not args.no_meshes)
        wrote = [str(path)] + ([] if args.no_meshes else [f"{out / 'meshes'}/hand_*.ply"])
        if args.video:
            wrote.append(str(clip_video(clip_from_prediction(out), out / "video.mp4")))
        tqdm.write(f"{traj_path}: {traj.num_frames} frames ({traj.side} hand, {traj.fps:g} fps), fit error "
                   f"{pred.fit_error_mm:.2f} mm -> {', '.join(wrote)}")
    return 0


def cmd_diagnose(args: argparse.Namespace) -> int:
    import pandas as pd

    from gears.diagnose import breakdown_table, distance_table, split_breakdown
    from pipeline.hand.model_file import read_hand_model

    predictions = Path(args.predictions_dir) / f"{args.split}.parquet"
    for path in (predictions, Path(args.frames_dir) / "sequences.parquet"):
        if not path.is_file():
            raise UserError(f"{path}: not found (run `make repro` first)")
    rows = split_breakdown(read_hand_model(args.hand), args.frames_dir, predictions, args.split)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(f"{args.split}: the networks' joint error (mm, before the MANO fit) by phase and joint group")
        print(breakdown_table(rows).to_string())
        print("\nby the true joint's distance to the surface (every predicted joint of every frame)")
        print(distance_table(rows).to_string())
    if args.csv:
        with atomic_path(args.csv) as tmp:
            rows.to_csv(tmp, index=False)
        print(f"per-frame rows -> {args.csv}")
    return 0


def cmd_example(args: argparse.Namespace) -> int:
    from gears.example import write_example

    paths = write_example(args.out, args.objects, args.object, args.hand, side=args.side, seed=args.seed,
                          overwrite=args.overwrite)
    out = Path(args.out)
    print(f"wrote {', '.join(str(p) for p in paths.values())}\nnext:\n"
          f"  gears predict --trajectory {paths['trajectory.npz']} --object {paths['object.ply']} "
          f"--side {args.side} --out {out / 'prediction'} --video\n"
          f"  gears view {out / 'prediction'} --truth {paths['truth.npz']}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from gears.viewer.app import serve
    from gears.viewer.sources import prediction_catalog, split_catalog

    if (args.out_dir is None) == (args.split is None):
        raise UserError("gears view: give a gears predict output directory or --split (val or test), not both")
    if args.out_dir is not None:
        catalog = prediction_catalog(args.out_dir, args.truth)
    else:
        catalog = split_catalog(args.hand, args.frames_dir, args.fits_dir, args.split)
    return serve(catalog, args.host, args.port)


def cmd_ablations(args: argparse.Namespace) -> int:
    import logging

    from gears.ablations import run_ablations
    from model.ablations import ROWS

    if args.list:
        for row in ROWS:
            print(f"{row.name:16} {row.label:34} " + ", ".join(f"{k}={v}" for k, v in row.overrides))
        return 0
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    ran = run_ablations(".", args.rows)
    print(f"ran {len(ran)} row(s){': ' + ', '.join(ran) if ran else ''}; records in reports/ablations/ "
          f"(then `dvc repro tables` writes Table 3 into reports/tables.md)")
    return 0


def cmd_repro(args: argparse.Namespace) -> int:
    import logging

    from gears.repro import run_repro

    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    run_repro(".", dvc=args.dvc)
    return 0


def cmd_curve(args: argparse.Namespace) -> int:
    from gears.curves import parse_settings, run_curve

    for path in (Path(args.frames_dir) / "sequences.parquet", Path(args.sphere_dir)):
        if not path.exists():
            raise UserError(f"{path}: not found (run `make repro` first: the curves train on its caches)")
    params, source = _read_params(args.params)
    if not source:
        raise UserError("gears curve: no params.yaml here (run it in the project root or give --params)")
    rec = run_curve(args.name, parse_settings(args.set), args.subset, args.out, params, frames_dir=args.frames_dir,
                    cube_dir=args.cube_dir, sphere_dir=args.sphere_dir, overwrite=args.overwrite)
    val = rec["val"]
    print(f"{args.name}: {rec['seconds']} s, {len(rec['val_loss'])} epochs, best epoch {rec['best_epoch']}; val windows "
          f"{val['init_mpjpe_mm']:.2f} -> {val['refined_mpjpe_mm']:.2f} mm -> {Path(args.out) / (args.name + '.json')}, "
          f"{Path(args.out) / 'curves.png'}")
    return 0


def cmd_bench_predict(args: argparse.Namespace) -> int:
    from gears.bench.predict import run_predict_bench

    params, source = _read_params(args.params)
    run_predict_bench(args.model, args.hand, args.frames_dir, threads=args.threads, repeats=args.repeats,
                      frames=args.frames, params=params, source=source)
    return 0


def cmd_bench_train(args: argparse.Namespace) -> int:
    from gears.bench.train import run_train_bench

    run_train_bench(args.hand, threads=args.threads, repeats=args.repeats, profiles=args.profiles,
                    sphere_fill=args.sphere_fill)
    return 0


def cmd_bench_render(args: argparse.Namespace) -> int:
    from gears.bench.render import run_render_bench

    run_render_bench(args.hand, frames=args.frames, panels=args.panels, repeats=args.repeats)
    return 0


def cmd_bench_pools(args: argparse.Namespace) -> int:
    from gears.bench.pools import run_pool_bench

    run_pool_bench(pools=args.pools, workers=args.workers, repeats=args.repeats)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gears", description="GEARS hand-object interaction synthesis")
    sub = parser.add_subparsers(dest="command", required=True)
    hand = sub.add_parser("hand", help="the hand model").add_subparsers(dest="hand_command", required=True)
    export = hand.add_parser("export", help="write the open MANO-format right hand")
    export.add_argument("--out", required=True, help="output .pkl path")
    export.set_defaults(func=cmd_hand_export)
    render = hand.add_parser("render", help="draw a hand model at rest and in poses (PNG)")
    render.add_argument("--out", required=True, help="output .png path")
    render.add_argument("--model", help="MANO-format file to draw (default: the open hand)")
    render.set_defaults(func=cmd_hand_render)
    info = hand.add_parser("info", help="print a hand model's measurements and mesh checks")
    info.add_argument("--model", help="MANO-format file (default: the open hand)")
    info.set_defaults(func=cmd_hand_info)

    data = sub.add_parser("data", help="datasets").add_subparsers(dest="data_command", required=True)
    synth = data.add_parser("synth", help="synthesize GRAB-format MoCap on a folder of meshes")
    synth.add_argument("--objects", required=True, help="folder of ply/obj/stl meshes (metres)")
    synth.add_argument("--out", required=True, help="output GRAB root (gets grab/, tools/, objects/)")
    synth.add_argument("--sequences", type=int, default=8, help="sequences per object")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--hand", help="MANO-format right hand (default: the open hand)")
    synth.add_argument("--workers", type=int, default=2)
    synth.set_defaults(func=cmd_data_synth)
    show = data.add_parser("show", help="contact sheet of synthesized grasps and sequence frames")
    show.add_argument("--out", required=True, help="output .png")
    show.add_argument("--grasps", default="data/static_grasps", help="ObMan-layout static grasps root")
    show.add_argument("--mocap", default="data/raw_mocap", help="GRAB-layout root")
    show.add_argument("--hand", default="data/hand/open_hand_right.pkl")
    show.add_argument("--count", type=int, default=5, help="panels per row")
    show.add_argument("--obman-seq", help="instead: draw one synthesized sequence of this obman_seqs folder "
                                          "(e.g. data/obman_seqs) as a strip of frames (the paper's Fig. 4)")
    show.add_argument("--index", type=int, default=0, help="with --obman-seq: which kept sequence (manifest order)")
    show.add_argument("--frames", type=int, default=6, help="with --obman-seq: frames in the strip")
    show.set_defaults(func=cmd_data_show)

    ev = sub.add_parser("evaluate", help="score a hand sequence against ground truth (MPJPE, PD, IV, C-IoU)")
    ev.add_argument("--pred", required=True, help="npz: vertices (T,V,3), joints (T,21,3)[, faces (F,3)]")
    ev.add_argument("--gt", required=True, help="npz like --pred: the ground truth")
    ev.add_argument("--object", required=True, help="object mesh (metres, its own frame)")
    ev.add_argument("--trajectory", required=True, help="npz: object_transl (T,3), object_orient (T,3) axis-angle")
    ev.add_argument("--iv-pitch", type=float, default=0.005, help="IV voxel pitch (m)")
    ev.add_argument("--model", default="data/hand/open_hand_right.pkl", help="hand model for the faces when the npz has none")
    ev.add_argument("--json", required=True, help="output JSON")
    ev.set_defaults(func=cmd_evaluate)

    pr = sub.add_parser("predict", help="synthesize the hand for a wrist + object trajectory and a mesh")
    pr.add_argument("--trajectory",
                    help="npz: wrist_transl (T,3) wrist joint, wrist_orient (T,3) MANO global orient, "
                         "object_transl (T,3), object_orient (T,3) axis-angle, fps")
    pr.add_argument("--trajectories", help="instead: a folder of such npz files, each predicted into --out/<name>/")
    pr.add_argument("--object", required=True, help="object mesh: ply, obj or stl, metres, its own frame "
                                                    "(with --trajectories: one for all, or a folder of <name>.ply)")
    pr.add_argument("--out", required=True, help="output directory (hands.npz, meshes/hand_*.ply)")
    pr.add_argument("--video", action="store_true", help="also write video.mp4 (hand and object, contact colours)")
    pr.add_argument("--side", choices=("right", "left"), default="right")
    pr.add_argument("--model", default="models", help="directory holding init.pt and disp.pt")
    pr.add_argument("--hand", help="MANO-format right-hand model: the one the networks were trained with "
                                   f"(default: the params' hand.model_path, else {DEFAULT_HAND})")
    pr.add_argument("--params", help="params.yaml with the predict/fit_mano settings; the frame rate and "
                                     "sensor settings are the model files', and a value here that "
                                     "disagrees with them is refused "
                                     "(default: ./params.yaml when present, else built-in defaults)")
    pr.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on a loaded machine)")
    pr.add_argument("--no-meshes", action="store_true", help="write hands.npz only")
    pr.set_defaults(func=cmd_predict)

    ex = sub.add_parser("example", help="write a ready-to-run gears predict input: a library object, a "
                                        "synthesized wrist + object trajectory and its true hand")
    ex.add_argument("--out", required=True, help="output folder (object.ply, trajectory.npz, truth.npz)")
    ex.add_argument("--objects", default="data/objects", help="object library (the objects stage's output)")
    ex.add_argument("--object", default="mug", help="which object (default: mug, a test-split object)")
    ex.add_argument("--side", choices=("right", "left"), default="right")
    ex.add_argument("--hand", default=DEFAULT_HAND, help="MANO-format right hand the sequence is made with")
    ex.add_argument("--seed", type=int, default=7, help="synthesizer seed (7: a take not in the dataset)")
    ex.add_argument("--overwrite", action="store_true", help="replace an earlier example's files in --out")
    ex.set_defaults(func=cmd_example)

    dg = sub.add_parser("diagnose", help="the networks' joint error by interaction phase and joint group")
    dg.add_argument("--split", default="val", help="split to break down (choices are made on val)")
    dg.add_argument("--frames-dir", default="data/frames")
    dg.add_argument("--predictions-dir", default="data/predictions", help="the predict stage's {split}.parquet")
    dg.add_argument("--hand", default=DEFAULT_HAND, help="MANO-format hand of the frames cache")
    dg.add_argument("--csv", help="also write the per-frame rows here")
    dg.set_defaults(func=cmd_diagnose)

    vw = sub.add_parser("view", help="watch a prediction or the evaluate segments in the browser (viser)")
    vw.add_argument("out_dir", nargs="?", help="a gears predict output directory (its hands.npz)")
    vw.add_argument("--truth", help="with OUT_DIR: npz of the true hand on the same frames (vertices, joints; "
                                    "e.g. gears example's truth.npz), shown beside the prediction")
    vw.add_argument("--split", help="instead: browse the evaluate segments of this split (val or test)")
    vw.add_argument("--frames-dir", default="data/frames", help="with --split: the frames cache")
    vw.add_argument("--fits-dir", default="data/fits", help="with --split: the fit_mano outputs ({split}.parquet)")
    vw.add_argument("--hand", default=DEFAULT_HAND, help="with --split: the MANO-format hand the fits use")
    vw.add_argument("--host", default="127.0.0.1", help="address to serve on (0.0.0.0: every interface)")
    vw.add_argument("--port", type=int, default=8080, help="port (the next free one when taken)")
    vw.set_defaults(func=cmd_view)

    rp = sub.add_parser("repro", help="dvc repro, its independent parts two at a time, each once what it reads is "
                                      "done (`make repro`; plain `dvc repro` gives the same results, one stage at "
                                      "a time)")
    rp.add_argument("--dvc", default="dvc", help="the dvc command")
    rp.set_defaults(func=cmd_repro)
    ab = sub.add_parser("ablations", help="the paper's Table 3: each ablation retrained as a DVC experiment "
                                          "(resumable; `make tables`)")
    ab.add_argument("--rows", nargs="+", default=None, help="rows to run (default: all; see --list)")
    ab.add_argument("--list", action="store_true", help="print the rows and their params overrides")
    ab.set_defaults(func=cmd_ablations)
    cv = sub.add_parser("curve", help="one learning-curve point of the displacement network: train_disp with "
                                      "some settings changed and/or half the training data, scored on val")
    cv.add_argument("name", help="the point's name (OUT/NAME.json)")
    cv.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a train_disp setting to change (repeatable), e.g. --set epochs=24 --set t0=24")
    cv.add_argument("--subset", choices=("all", "half_records", "half_objects"), default="all",
                    help="training data: all, every other recording of each object, or every other object")
    cv.add_argument("--out", default="reports/curves", help="folder of the results and curves.png")
    cv.add_argument("--params", help="params.yaml (default: ./params.yaml)")
    cv.add_argument("--overwrite", action="store_true", help="replace an earlier OUT/NAME.json")
    cv.add_argument("--frames-dir", default="data/frames")
    cv.add_argument("--cube-dir", default="data/cube")
    cv.add_argument("--sphere-dir", default="data/sphere")
    cv.set_defaults(func=cmd_curve)

    bench = sub.add_parser("bench", help="benchmarks that print figures").add_subparsers(dest="bench_command",
                                                                                        required=True)
    sensors = bench.add_parser("sensors", help="cube + sphere extraction vs the published way; cache size")
    sensors.add_argument("--frames-dir", default="data/frames")
    sensors.add_argument("--cube-dir", default="data/cube")
    sensors.add_argument("--model", default="data/hand/open_hand_right.pkl", help="MANO-format hand model")
    sensors.add_argument("--frames", type=int, default=1000, help="frames our sensors process")
    sensors.add_argument("--reference-frames", type=int, default=100, help="of those, frames the reference processes")
    sensors.add_argument("--skip-epoch", action="store_true", help="skip the training-epoch read")
    sensors.add_argument("--json", help="also write the figures here")
    sensors.set_defaults(func=cmd_bench_sensors)
    bm = bench.add_parser("metrics", help="ms per frame of the four metrics")
    bm.add_argument("--model", default="data/hand/open_hand_right.pkl", help="MANO-format hand model")
    bm.add_argument("--frames", type=int, default=40)
    bm.add_argument("--iv-pitch", type=float, default=0.005)
    bm.add_argument("--against", metavar="REV", help="also time the metrics code of this git revision (e.g. main) "
                                                     "against this tree, interleaved, and print the ratio")
    bm.set_defaults(func=cmd_bench_metrics)
    bp = bench.add_parser("predict", help="seconds for a 30-frame window through the whole method, fit included")
    bp.add_argument("--model", default="models", help="directory with init.pt and disp.pt (absent: untrained nets)")
    bp.add_argument("--hand", default="data/hand/open_hand_right.pkl")
    bp.add_argument("--frames-dir", default="data/frames", help="a test segment is taken from here when present")
    bp.add_argument("--frames", type=int, default=30)
    bp.add_argument("--threads", type=int, default=1)
    bp.add_argument("--repeats", type=int, default=5)
    bp.add_argument("--params", help="params.yaml with the sensor/predict/fit_mano settings "
                                     "(default: ./params.yaml when present, else built-in defaults)")
    bp.set_defaults(func=cmd_bench_predict)
    bt = bench.add_parser("train", help="seconds per training step of each network and per 30-frame window "
                                        "(networks forward, MANO fit); compare --threads 1 and 2")
    bt.add_argument("--hand", default="data/hand/open_hand_right.pkl", help="MANO-format hand model")
    bt.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own choice)")
    bt.add_argument("--repeats", type=int, default=5)
    bt.add_argument("--profiles", nargs="+", default=["default", "paper"], help="network profiles to time")
    bt.add_argument("--sphere-fill", type=float, default=0.5,
                    help="fraction of valid sphere points (near joints fill K, far ones are empty)")
    bt.set_defaults(func=cmd_bench_train)
    br = bench.add_parser("render", help="ms per video frame of hand-and-object panels: the pipeline's renderer "
                                         "beside matplotlib's 3-D axes")
    br.add_argument("--hand", default="data/hand/open_hand_right.pkl", help="MANO-format hand model")
    br.add_argument("--frames", type=int, default=10)
    br.add_argument("--panels", type=int, default=3)
    br.add_argument("--repeats", type=int, default=3)
    br.set_defaults(func=cmd_bench_render)
    bpo = bench.add_parser("pools", help="seconds to start the stages' process pools: the preloaded fork server "
                                         "beside spawn")
    bpo.add_argument("--pools", type=int, default=4, help="pools opened in a row by one process")
    bpo.add_argument("--workers", type=int, default=2)
    bpo.add_argument("--repeats", type=int, default=2)
    bpo.set_defaults(func=cmd_bench_pools)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_command(lambda: args.func(args), "gears")


def run() -> NoReturn:
    """The ``gears`` console command (pyproject.toml): glibc's allocator set as in the stages
    (:func:`pipeline.allocator.keep_freed_memory`), :func:`main`, then the process exits."""
    keep_freed_memory()
    exit_process(main())


if __name__ == "__main__":
    run()
