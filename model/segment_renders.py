"""The evaluate stage's pictures of a split (plots/predict/{split}/): for the first segments
of distinct objects, PNG stills of the ground truth beside every fitted variant at a few
evenly spaced frames, and an MP4 of the whole segment with the ground truth, the full model
and the initializer side by side, the object in contact colours, each panel's PD and C-IoU
and a frame counter (:func:`model.clips.clip_video`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from model.clips import TRUTH, clip_from_split, clip_video
from model.predictions import split_sequences
from pipeline.hand.model_file import HandModelData
from pipeline.hand.render import hand_and_object, render_meshes
from pipeline.parallel import ParallelParams, map_jobs

VIDEO_LABELS = (TRUTH, "full", "init_only")


def still_frames(num_frames: int, count: int) -> list[int]:
    """``count`` evenly spaced interior frames of a segment of ``num_frames`` (sorted, unique)."""
    return sorted({int(round((i + 1) * (num_frames - 1) / (count + 1))) for i in range(count)})


@dataclass(frozen=True)
class _RenderJob:
    """Renders one segment (picklable, for :func:`pipeline.parallel.map_jobs`)."""

    hand_data: HandModelData
    frames_dir: Path
    fits_path: Path
    split: str
    out_dir: Path
    stills: int
    fps: float
    video: bool

    def __call__(self, sequence: str) -> list[list[Path]]:
        clip = clip_from_split(self.hand_data, self.frames_dir, self.fits_path, self.split, sequence, self.fps)
        stem = sequence.replace("/", "_")
        paths = []
        for f in still_frames(clip.num_frames, self.stills):
            obj = clip.object_at(f)
            panels = [(label, *hand_and_object(v[f], clip.hand_faces, obj, clip.object_faces))
                      for label, v in clip.hands.items()]
            paths.append(render_meshes(panels, self.out_dir / f"{stem}_{f:04d}.png"))
        if self.video:
            labels = tuple(label for label in VIDEO_LABELS if label in clip.hands)
            paths.append(clip_video(clip, self.out_dir / f"{stem}.mp4", labels))
        return [paths]


def render_split(hand_data: HandModelData, frames_dir: str | Path, fits_path: str | Path, out_dir: str | Path,
                 split: str, fps: float, sequences: int = 3, stills: int = 2, video: bool = True,
                 workers: int = 1, threads: int = 1, parallel: ParallelParams = ParallelParams()) -> list[Path]:
    """Render the first ``sequences`` segments of distinct objects of ``split`` (name order)
    into ``out_dir``: ``{sequence}_{frame}.png`` stills at ``stills`` frames each and, when
    ``video``, ``{sequence}.mp4`` at ``fps`` (the frames cache's rate); sequence names with
    '/' -> '_'. ``workers`` processes, one segment each. Returns the paths, sorted."""
    seqs = split_sequences(Path(frames_dir), split).drop_duplicates("object").head(sequences)
    job = _RenderJob(hand_data, Path(frames_dir), Path(fits_path), split, Path(out_dir), stills, fps, video)
    names = list(seqs["sequence"])
    done = map_jobs(job, names, min(workers, len(names)), f"render {split}", "segment", [1] * len(names),
                    torch_threads=threads, parallel=parallel)
    return sorted(p for paths in done for p in paths)
