"""A run's checkpoints (one orbax folder per part: training state, best weights) committed as one
step by checkpoint.json, which records the step and every file's sha256 and is checked on load."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import orbax.checkpoint as ocp

from symjax.io import DamagedFile, check_sha256, read_json, sha256, write_json
from symjax.train.ckpt import CheckpointError

RECORD = "checkpoint.json"  # in the run's folder
_TMP = ".orbax-checkpoint-tmp"  # orbax's name for a step still being written


class Checkpoints:
    """One orbax CheckpointManager per checkpoint folder of a run (`run.checkpoints`), and the
    record `run.out/checkpoint.json` of the step they hold together.

    A step counts once every folder holds it and the record names it (written last, atomically):
    a run killed between the folders' saves leaves the step it had before, and the next save
    deletes what the killed one left. The committed step's files are checked against their
    recorded sha256 here, before anything of them is read."""

    def __init__(self, run):
        self.out = Path(run.out).resolve()
        self.dirs = tuple(Path(d).resolve() for d in run.checkpoints)
        self.record = self.out / RECORD
        root = os.path.commonpath([str(d) for d in self.dirs])
        self.fix = (
            f"delete {root} and {self.record}, then run the same command again (this network "
            "trains again from the start)"
        )
        # the folders keep every step; save() deletes the others once one is committed
        opts = ocp.CheckpointManagerOptions(max_to_keep=None)
        self.managers = [ocp.CheckpointManager(d, options=opts) for d in self.dirs]
        self.step, self.files = self._read_record()
        if self.step is not None:
            self._verify()

    def _read_record(self) -> tuple[int | None, dict]:
        rec = read_json(self.record, fix=self.fix)
        if rec is None:
            if any(m.all_steps() for m in self.managers):
                raise CheckpointError(
                    f"{self.dirs[0]} holds checkpoints that {self.record} does not record "
                    f"(written by an older version, or the record was lost): {self.fix}"
                )
            return None, {}
        step, files = (rec.get("step"), rec.get("files")) if isinstance(rec, dict) else (0, 0)
        if not (step is None or type(step) is int) or not isinstance(files, dict):
            raise DamagedFile(f"{self.record} is not a checkpoint record (damaged): {self.fix}")
        return step, files

    def _verify(self) -> None:
        on_disk = set(self._listing(self.step))
        for rel in sorted(on_disk | set(self.files)):
            want = self.files.get(rel)
            if want is None:
                raise DamagedFile(f"{self.out / rel} is not in {self.record}: {self.fix}")
            check_sha256(self.out / rel, want, f"the checkpoint is damaged; {self.fix}")

    def _listing(self, step: int) -> list[str]:
        """The files of `step` in every folder, relative to the run's folder."""
        out = []
        for d in self.dirs:
            for dirpath, _, names in os.walk(d / str(step)):
                out += [os.path.relpath(os.path.join(dirpath, n), self.out) for n in names]
        return out

    def latest(self) -> int | None:
        """The epoch of the committed checkpoint, or None."""
        return self.step

    def _drop_all_but(self, keep: int | None) -> None:
        """Delete every step but `keep` from every folder (a killed save's or the previous step),
        and orbax's unfinished step folders."""
        for mgr, d in zip(self.managers, self.dirs, strict=True):
            for s in mgr.all_steps():
                if s != keep:
                    mgr.delete(s)
            for p in d.glob("*") if d.is_dir() else ():
                if p.is_dir() and (_TMP in p.name or (p.name.isdigit() and p.name != str(keep))):
                    shutil.rmtree(p)

    def save(self, epoch: int, state: dict, extra: tuple = ()) -> None:
        """state (with `epoch`) into the first folder, the trees of `extra` into the others, then
        the record of them all (the commit), then the previous step goes."""
        if not self.record.exists():  # from here on, a step folder the record lacks is ours
            write_json(self.record, {"step": None, "files": {}})
        self._drop_all_but(self.step)
        first, *others = self.managers
        first.save(epoch, args=ocp.args.StandardSave({**state, "epoch": epoch}), force=True)
        for mgr, tree in zip(others, extra, strict=True):
            mgr.save(epoch, args=ocp.args.StandardSave(tree), force=True)
        for mgr in self.managers:
            mgr.wait_until_finished()
        files = {rel: sha256(self.out / rel) for rel in sorted(self._listing(epoch))}
        write_json(self.record, {"step": epoch, "files": files})
        self.step, self.files = epoch, files
        self._drop_all_but(epoch)

    def describe(self) -> str:
        """Where a failed run can go on from: the last checkpoint that exists, or none."""
        if self.step is None:
            return f"no checkpoint was written in {self.dirs[0]}"
        return f"the last checkpoint, after epoch {self.step}, is kept in {self.dirs[0]}"
