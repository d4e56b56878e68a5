"""``make repro`` / ``gears repro``: ``dvc repro`` with the pipeline's two independent arms side
by side.

GEARS's arm (train_init .. fit_mano) and the baselines' arm (baseline_features .. fit_baseline)
read only the data stages' outputs and each other's never. On a small CPU each training is
faster per core on one thread than on two (docs/experiments.md, 12-21: two one-thread
trainings side by side do 1.35-1.54x the work of one on two threads), so ``gears repro`` runs
the stages both arms need first, then the two arms as two ``dvc --wait-for-lock repro``
processes at once (DVC holds its repository lock only while it reads or writes dvc.lock, not
while a stage's command runs), then the stages that read both. Every stage runs as
``dvc repro --single-item`` in an order that puts it after every stage it reads, so each is
skipped, taken from the run cache or run exactly as a plain ``dvc repro`` would.
"""

from __future__ import annotations

import io
import logging
import os
import re
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import BinaryIO, Mapping, Sequence, TextIO

from pipeline.errors import UserError

log = logging.getLogger("gears.repro")
# each arm's last stages: a name, or a foreach group's name (all of its items)
ARMS = (("gears", ("fit_mano",)), ("baselines", ("fit_baseline",)))
PROGRESS_EVERY_S = 20.0
ANSI_ESCAPE = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")   # an arm's progress bars (carriage-return updates) echoed at most this often


class ReproError(UserError):
    """A dvc.yaml without an arm's last stages, or a failed ``dvc repro``."""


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


def plan_repro(deps: Mapping[str, set[str]], arms: Sequence[tuple[str, Sequence[str]]] = ARMS
               ) -> tuple[list[str], list[tuple[str, list[str]]], list[str]]:
    """Split a pipeline into what runs before, beside and after its arms.

    ``deps``: every stage -> the stages whose outputs it reads. ``arms``: (name, last stages),
    a last stage given by its name or its foreach group's name. Returns ``(first, lanes,
    last)``: ``first``, every stage that two arms both need (with its ancestors); ``lanes``,
    (name, stages) per arm: the rest of what its last stages need, so that no lane's stage
    reads another lane's; ``last``, every other stage. Each list is in an order that puts
    a stage after every stage it reads; together they hold every stage once."""
    order = _stable_order(deps)
    own: list[tuple[str, set[str]]] = []
    for name, heads in arms:
        tips = {s for s in deps if any(_matches(s, h) for h in heads)}
        if not tips:
            raise ReproError(f"dvc.yaml: no stage {' or '.join(heads)} (the {name} arm of gears repro)")
        own.append((name, _ancestors(deps, tips)))
    counts = Counter(s for _, stages in own for s in stages)
    first = _ancestors(deps, {s for s, n in counts.items() if n > 1})
    lanes = [(name, [s for s in order if s in stages and s not in first]) for name, stages in own]
    in_lanes = {s for _, stages in lanes for s in stages}
    return ([s for s in order if s in first], lanes,
            [s for s in order if s not in first and s not in in_lanes])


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
    """Copy a lane's output to ``out``, each line prefixed with ``[name]``; of its progress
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


def run_repro(root: str | Path = ".", dvc: str = "dvc", arms: Sequence[tuple[str, Sequence[str]]] = ARMS,
              out: TextIO | None = None) -> None:
    """Reproduce the pipeline at ``root``: the shared stages, then each arm in its own ``dvc``
    process, all at once, then the rest. An arm that fails lets the other finish (its results
    are kept) and then raises ReproError."""
    root = Path(root)
    out = out or sys.stdout
    first, lanes, last = plan_repro(stage_graph(root), arms)
    for what, stages in (("first", first), *((f"arm {n}", s) for n, s in lanes), ("last", last)):
        log.info("%s: %s", what, " ".join(stages))

    def serial(stages: list[str], what: str) -> None:
        if stages and _repro(dvc, stages, root).wait() != 0:
            raise ReproError(f"dvc repro of the {what} stages failed (its output is above)")

    serial(first, "shared")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs, echoes = [], []
    for name, stages in lanes:
        if not stages:
            continue
        proc = _repro(dvc, stages, root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
        echo = threading.Thread(target=_echo, args=(name, proc.stdout, out, PROGRESS_EVERY_S), daemon=True)
        echo.start()
        procs.append((name, proc))
        echoes.append(echo)
    try:
        codes = [(name, proc.wait()) for name, proc in procs]
    except BaseException:
        for _, proc in procs:
            proc.terminate()
        raise
    for echo in echoes:
        echo.join()
    failed = [f"{name} (exit {code}; its lines above start with [{name}])" for name, code in codes if code != 0]
    if failed:
        raise ReproError(f"dvc repro of the {' and the '.join(failed)} arm failed")
    serial(last, "remaining")
