"""The host shell of every training loop: resume, epochs, metrics, NaN stop, checkpoints."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

from symjax.io import DamagedFile, atomic_write
from symjax.train.checkpoints import Checkpoints
from symjax.train.ckpt import restore, saved_tree

__all__ = ["Checkpoints", "Epoch", "Run", "TrainingError", "resume", "train_epochs"]


class TrainingError(RuntimeError):
    """Training cannot go on (NaN loss, unknown variant); the message says where."""


@dataclasses.dataclass(frozen=True)
class Run:
    """What the shell needs to know of a run: its name in messages and on the progress bar, its
    folder (metrics.jsonl), its length, how often it checkpoints, and its checkpoint folders
    (the first holds the training state and is resumed from; the others are written beside it,
    e.g. the best weights)."""

    name: str
    out: Path
    epochs: int
    checkpoint_every: int
    checkpoints: tuple[Path, ...]
    seeds: tuple[int, ...] | None = None  # the losses' leading axis, named in NaN messages
    progress: bool = True
    stop_after: int | None = None  # end after this many epochs in this call (tests of resuming)

    @property
    def metrics(self) -> Path:
        return Path(self.out) / "metrics.jsonl"


@dataclasses.dataclass(frozen=True)
class Epoch:
    """What an epoch body reports: per-step training losses [steps] (or [seeds, steps]), the
    validation losses by metrics name (scalars or [seeds]), the other metrics.jsonl fields, the
    progress-bar fields, and whether the run is finished after it (early stopping)."""

    train_loss: np.ndarray
    val: dict[str, Any] = dataclasses.field(default_factory=dict)
    row: dict[str, Any] = dataclasses.field(default_factory=dict)
    postfix: dict[str, Any] = dataclasses.field(default_factory=dict)
    done: bool = False


def resolve_epoch_mode(mode: str) -> str:
    """auto -> scan on an accelerator; loop on CPU, where XLA runs a scanned epoch ~5x slower than
    the same jitted steps called from Python (measured on the 2-core CPU: 5.5 s vs 1.0 s)."""
    if mode == "auto":
        return "scan" if jax.default_backend() != "cpu" else "loop"
    if mode not in ("scan", "loop"):
        raise TrainingError(f"unknown epoch mode {mode!r}: choose auto, scan or loop")
    return mode


def truncate_metrics(path: Path, epoch: int) -> None:
    """Drop the lines of metrics.jsonl past `epoch`, the checkpoint being resumed from, so that
    the file holds each epoch once. A half-written last line (a kill while it was written) is
    past that checkpoint and goes too; a broken line before it is refused (DamagedFile)."""
    if not path.exists():
        return
    lines = [s for s in path.read_text().splitlines() if s.strip()]
    keep = []
    for i, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if i == len(lines):
                break
            raise DamagedFile(
                f"{path}:{i} is not a JSON record (damaged): delete that line and run the same "
                "command again"
            ) from None
        if row["epoch"] <= epoch:
            keep.append(line)
    if len(keep) < len(lines) or not path.read_text().endswith("\n"):
        # a finished run that is only loaded stays untouched
        atomic_write(path, lambda f: f.write("".join(s + "\n" for s in keep).encode()))


def resume(run: Run, ckpts: Checkpoints, template: dict, optional: tuple[str, ...] = ()):
    """(state, epoch): the newest checkpoint in the structure of `template` (a dict of trees),
    or (None, 0) when there is none; metrics.jsonl is trimmed to that epoch either way. Keys in
    `optional` are restored only where the checkpoint has them (older runs), else the
    template's values stand."""
    step = ckpts.latest()
    if step is None:
        truncate_metrics(run.metrics, 0)
        return None, 0
    saved = saved_tree(ckpts.dirs[0], step)
    want = {k: v for k, v in template.items() if k not in optional or k in saved}
    state = restore(ckpts.managers[0], step, {**want, "epoch": 0})
    epoch = int(state.pop("epoch"))
    truncate_metrics(run.metrics, epoch)
    return {**template, **state}, epoch


def _first_nonfinite(x: np.ndarray) -> tuple[int, ...] | None:
    bad = np.argwhere(~np.isfinite(np.asarray(x)))
    return tuple(int(i) for i in bad[0]) if len(bad) else None


def _seed_note(run: Run, where: tuple[int, ...]) -> str:
    return f", seed {run.seeds[where[0]]}" if run.seeds is not None and len(where) else ""


def check_finite(run: Run, ckpts: Checkpoints, epoch: int, report: Epoch) -> None:
    """TrainingError (one line) when a training or validation loss of epoch `epoch` (1-based, as
    in metrics.jsonl) is NaN or inf: which loss, the step and seed, and the checkpoint that is
    left to resume from."""
    losses = np.asarray(report.train_loss)
    where = _first_nonfinite(losses)
    if where is not None:
        steps = losses.shape[-1] if losses.ndim else 1
        step = where[-1] if where else 0
        raise TrainingError(
            f"{run.name}: NaN/inf loss at epoch {epoch}, step {step} (global step "
            f"{(epoch - 1) * steps + step}{_seed_note(run, where[:-1])}); {ckpts.describe()}"
        )
    for key, value in report.val.items():
        where = _first_nonfinite(value)
        if where is not None:
            raise TrainingError(
                f"{run.name}: NaN/inf validation loss ({key}) at epoch {epoch}"
                f"{_seed_note(run, where)}; {ckpts.describe()}"
            )


def _json(x):
    return np.asarray(x).tolist() if isinstance(x, (np.ndarray, np.generic)) else x


def train_epochs(
    run: Run,
    ckpts: Checkpoints,
    state: dict,
    start: int,
    body: Callable[[dict, int], tuple[dict, Epoch]],
    extra: Callable[[dict], tuple] = lambda state: (),
    finished: bool = False,
    load_only: bool = False,
) -> dict:
    """Run epochs start..end of `body(state, epoch) -> (state, Epoch)` (epoch 0-based) and
    return the last state. Each epoch: one metrics.jsonl line (epoch 1-based, seconds, the
    body's row), the NaN/inf check (`check_finite`, before anything of it is written), and a
    checkpoint of state (and `extra(state)` into the other folders) every
    run.checkpoint_every epochs, at the end and when the body says done.

    A run resumed at its end, or `finished` (it stopped early before), trains nothing: its state
    is what was restored (a run of 0 epochs checkpoints its initial state, so that the next call
    loads it). load_only: such a run is required, TrainingError otherwise."""
    end = run.epochs if run.stop_after is None else min(run.epochs, start + run.stop_after)
    if finished:
        end = start
    if load_only and start < end:
        raise TrainingError(
            f"{run.out} holds no finished {run.name} network ("
            + (f"training stopped at epoch {start} of {end}" if start else "none trained")
            + "): run the train stage first"
        )
    bar = tqdm(
        range(start, end),
        initial=start,
        total=run.epochs,
        disable=not run.progress,
        desc=f"train {run.name}" + (f" x{len(run.seeds)} seeds" if run.seeds else ""),
        unit="epoch",
    )
    # nothing to train (a finished run, loaded): its folder is left as it is, read-only or not
    log = run.metrics.open("a") if start < end else contextlib.nullcontext()
    with bar, log:
        for epoch in bar:
            t0 = time.perf_counter()
            state, report = body(state, epoch)
            check_finite(run, ckpts, epoch + 1, report)
            row = {"epoch": epoch + 1, "seconds": time.perf_counter() - t0, **report.row}
            log.write(json.dumps({k: _json(v) for k, v in row.items()}) + "\n")
            log.flush()
            bar.set_postfix(**report.postfix)
            if (epoch + 1) % run.checkpoint_every == 0 or epoch + 1 == end or report.done:
                ckpts.save(epoch + 1, state, extra(state))
            if report.done:
                break
    if start >= end and ckpts.latest() is None:
        ckpts.save(end, state, extra(state))
    return state
