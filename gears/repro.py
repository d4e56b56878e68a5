"""``make repro`` / ``gears repro``: ``dvc repro`` with the pipeline's independent parts side by
side, two at a time.

The pipeline is cut into jobs (:data:`JOBS`): the hand and the object library; the synthetic
MoCap and ObMan sequences beside the real takes' conversion; the frames and the cube; GEARS's
trainings; the baselines' features and trainings; the baselines' predictions and fits; GEARS's
prediction and fit; the size benchmark; the real benchmark; the pictures; the scores; the
report. Each job runs as one ``dvc --wait-for-lock
repro --single-item`` process over its stages, in an order that puts every stage after every
stage it reads, as soon as every job it reads from is done, at most :data:`LANES` at once, in
the order of :data:`JOBS` when more are ready. So each stage is skipped, taken from the run
cache or run exactly as a plain ``dvc repro`` would, and nothing waits for what it does not
read: the size benchmark (which needs the trained networks only) runs beside GEARS's fit, the
pictures beside the scores. DVC holds its repository lock only while it reads or writes
dvc.lock, not while a stage's command runs. On a small CPU each training is faster per core on
one thread than on two (docs/experiments.md, 12-21: two one-thread trainings side by side do
1.35-1.54x the work of one on two threads), so GEARS's trainings run beside the baselines'.
"""

from __future__ import annotations

import io
import logging
import os
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import BinaryIO, Mapping, Sequence, TextIO

from pipeline.errors import UserError

log = logging.getLogger("gears.repro")
# (job, its last stages: a name, or a foreach group's name for all of its items), in the order
# they start when several are ready; each job is what its last stages need that no earlier job
# holds, and a last job ("rest") takes any stage left
JOBS = (("sources", ("hand_model", "objects")),
        ("mocap", ("obman_seqs",)),
        ("real", ("real_mocap",)),
        ("data", ("cube",)),
        ("gears", ("train_disp",)),
        ("baselines", ("train_baseline",)),
        ("baseline fits", ("fit_baseline",)),
        ("gears fit", ("fit_mano",)),
        ("size", ("size_benchmark",)),
        ("real benchmark", ("real_benchmark",)),
        ("evaluate", ("evaluate",)),
        ("render", ("render",)),
        ("tables", ("tables",)))
LANES = 2
PROGRESS_EVERY_S = 20.0   # a job's progress-bar updates (after a carriage return) echoed at most this often
ANSI_ESCAPE = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


class ReproError(UserError):
    """A dvc.yaml without a job's last stages, or a failed ``dvc repro``."""


def _matches(stage: str, head: str) -> bool:
    return stage == head or stage.startswith(head + "@")


def _ancestors(deps: Mapping[str, set[str]], stages: set[str]) -> set[str]:
    seen, todo = set(), list(stages)
    while todo:
        s = todo.pop()
        if s not in seen:
            seen.add(s)
            todo.extend(deps.get(s, ()))
    return seen


def _stable_order(deps: Mapping[str, set[str]]) -> list[str]:
    """The stages in ``deps``'s order, except that each comes after every stage it reads."""
    order: list[str] = []
    done: set[str] = set()
    pending = list(deps)
    while pending:
        ready = next((s for s in pending if set(deps[s]) <= done), None)
        if ready is None:
            raise ReproError(f"dvc.yaml: the stages {', '.join(pending)} read each other's outputs in a cycle")
        order.append(ready)
        done.add(ready)
        pending.remove(ready)
    return order


def plan_repro(deps: Mapping[str, set[str]], jobs: Sequence[tuple[str, Sequence[str]]] = JOBS
               ) -> list[tuple[str, list[str], set[str]]]:
    """Cut a pipeline into jobs.

    ``deps``: every stage -> the stages whose outputs it reads. ``jobs``: (name, last stages)
    in priority order, a last stage given by its name or its foreach group's name. Returns
    (name, stages, the names of the jobs it reads from) per job that has stages, in that
    order, then a job "rest" with any stage no job's last stages need. A job's stages are what
    its last stages need (themselves included) that no earlier job holds, in an order that
    puts each after every stage it reads; so a job reads only from itself and earlier jobs,
    and every stage is in exactly one job."""
    order = _stable_order(deps)
    owner: dict[str, str] = {}
    plan: list[tuple[str, list[str], set[str]]] = []

    def add(name: str, stages: set[str]) -> None:
        members = [s for s in order if s in stages and s not in owner]
        if not members:
            return
        owner.update((s, name) for s in members)
        reads = {owner[d] for s in members for d in deps[s]} - {name}
        plan.append((name, members, reads))

    for name, heads in jobs:
        tips = {s for s in deps if any(_matches(s, h) for h in heads)}
        if not tips:
            raise ReproError(f"dvc.yaml: no stage {' or '.join(heads)} (the {name} job of gears repro)")
        add(name, _ancestors(deps, tips))
    add("rest", set(deps))
    return plan


def stage_graph(root: Path) -> dict[str, set[str]]:
    """Every stage of the DVC project at ``root`` -> the stages whose outputs it reads (DVC's
    own graph of dvc.yaml)."""
    from dvc.exceptions import DvcException
    from dvc.repo import Repo

    try:
        with Repo(str(root)) as repo:
            graph = repo.index.graph
    except DvcException as exc:
        raise ReproError(f"{root / 'dvc.yaml'}: {str(exc).splitlines()[0]}") from None
    return {stage.name: {dep.name for dep in graph.successors(stage)} for stage in graph.nodes}


def _echo(name: str, stream: BinaryIO, out: TextIO, every_s: float) -> None:
    """Copy a job's output to ``out``, each line prefixed with ``[name]``; of its progress
    bars' updates (text after a carriage return, or moved by a cursor escape: tqdm's nested
    bars), at most one per ``every_s`` seconds, without the escapes."""
    shown = -every_s
    after_cr = False
    for piece in io.TextIOWrapper(stream, encoding="utf-8", errors="replace", newline=""):
        progress = after_cr or "\x1b[" in piece
        after_cr = piece.endswith("\r")
        text = ANSI_ESCAPE.sub("", piece).strip("\r\n")
        if not text.strip():
            continue
        if progress or after_cr:
            now = time.monotonic()
            if now - shown < every_s:
                continue
            shown = now
        out.write(f"[{name}] {text}\n")
        out.flush()


def _repro(dvc: str, stages: Sequence[str], root: Path, **popen) -> subprocess.Popen:
    return subprocess.Popen([dvc, "--wait-for-lock", "repro", "--single-item", *stages], cwd=root, **popen)


def run_repro(root: str | Path = ".", dvc: str = "dvc", jobs: Sequence[tuple[str, Sequence[str]]] = JOBS,
              lanes: int = LANES, out: TextIO | None = None) -> None:
    """Reproduce the pipeline at ``root``: each job of :func:`plan_repro` in its own ``dvc``
    process once the jobs it reads from are done, at most ``lanes`` at once, its output lines
    prefixed with ``[job]``. A job that fails lets the running ones finish (their results are
    kept), starts nothing new, and then raises ReproError naming it."""
    if lanes < 1:
        raise ValueError(f"lanes must be at least 1, got {lanes}")
    root = Path(root)
    out = out or sys.stdout
    plan = plan_repro(stage_graph(root), jobs)
    for name, stages, reads in plan:
        log.info("%s: %s%s", name, " ".join(stages), f" (after {', '.join(sorted(reads))})" if reads else "")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    finished: queue.Queue[tuple[str, int]] = queue.Queue()
    pending = list(plan)
    running: dict[str, tuple[subprocess.Popen, threading.Thread]] = {}
    done: set[str] = set()
    failed: list[str] = []

    def start(name: str, stages: list[str]) -> None:
        proc = _repro(dvc, stages, root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)

        def follow() -> None:
            _echo(name, proc.stdout, out, PROGRESS_EVERY_S)
            finished.put((name, proc.wait()))

        thread = threading.Thread(target=follow, daemon=True)
        thread.start()
        running[name] = (proc, thread)

    try:
        while True:
            if not failed:
                for job in [j for j in pending if j[2] <= done][:lanes - len(running)]:
                    start(job[0], job[1])
                    pending.remove(job)
            if not running:
                break
            name, code = finished.get()
            running.pop(name)[1].join()
            if code == 0:
                done.add(name)
            else:
                failed.append(f"{name} (exit {code}; its lines above start with [{name}])")
    except BaseException:
        for proc, _ in running.values():
            proc.terminate()
        raise
    if failed:
        raise ReproError(f"dvc repro of the {' and the '.join(failed)} job failed")
    if pending:   # a guard, not a path: plan_repro's jobs read only from earlier jobs
        raise ReproError(f"gears repro: the jobs {', '.join(j[0] for j in pending)} could not start")
