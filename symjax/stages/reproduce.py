"""`symjax reproduce`: every stage of the paper in order, each resumable, then results.json,
report.md, figures/ and config.json.

Stages and where they write (under --out):
  collect  data/                    the exploration dataset (resumes shard by shard)
  train    train/                   Table I: variants x seeds (resumes from checkpoints)
  cnmp     plan/agent, plan/cnmp_results.json   the agent: library + CNMP of seed 0 of `ours`
  tasks    plan/results.json        Table II, ours (Task 1 and Task 2 on the seen objects)
  oracle   plan/oracle_results.json  the same tests with exact-IK execution and recorded-mean
                                    libraries in place of the learned parts (the ceiling)
  fewshot  plan/fewshot_results.json   Table III, effect matching vs visual symbols
  baseline baseline/results.json    Diffusion Policy on the seen and novel objects
  ablation ablation/results.json    action bits s_a in {4, 5, 6}
  videos   videos/*.gif             a few planned executions (skipped without OpenGL)
A finished stage is recorded in stages.json with its wall time and is not run again.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from pathlib import Path

from symjax.config import Config, differences
from symjax.fingerprint import field_at

STAGES = (
    "collect", "train", "cnmp", "tasks", "oracle", "fewshot", "baseline", "ablation", "videos",
)  # fmt: skip


class StageError(RuntimeError):
    """A stage that cannot run (e.g. an earlier stage's output is missing)."""


def _write_json(path: Path, obj) -> None:
    """Atomic: a half-written file never replaces a good one."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True))
    os.replace(tmp, path)


# config fields that say how a run is executed, not what it computes
_EXECUTION_ONLY = ("devices",)


def _check_config(cfg: Config, out: Path) -> None:
    """Refuse to resume into a directory made with a different config (every field but those
    that only say how it runs); record the resolved config there otherwise."""
    path = out / "config.json"
    new = cfg.to_dict()
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("collect", {}).get("backend") == "auto":  # written before it was resolved
            old["collect"]["backend"] = new["collect"]["backend"]
        diff = [d for d in differences(old, new) if d not in _EXECUTION_ONLY]
        if diff:
            first = diff[0]
            a, b = field_at(old, first), field_at(new, first)
            more = f" (and {len(diff) - 1} more: {', '.join(diff[1:4])})" if len(diff) > 1 else ""
            raise StageError(
                f"{out} holds a run with {first} = {json.dumps(a)}, this call asks for "
                f"{json.dumps(b)}{more}; use another --out or the run's preset and overrides"
            )
    _write_json(path, new)


class Runner:
    """Runs the stages of one reproduction in order, skipping those recorded as done. Stages after
    `cnmp` load the run's agent (plan/agent); none of them trains it again."""

    def __init__(self, cfg: Config, out: Path, backend: str, progress: bool):
        self.cfg, self.out, self.backend, self.progress = cfg, out, backend, progress
        self.state_path = out / "stages.json"
        self.state = json.loads(self.state_path.read_text()) if self.state_path.exists() else {}
        self._agent = self._ds = None

    @property
    def data(self) -> Path:
        return self.out / "data"

    def dataset(self):
        if self._ds is None:
            from symjax.data.dataset import load_dataset

            self._ds = load_dataset(self.data)
        return self._ds

    def agent(self):
        if self._agent is None:
            from symjax.act.agent import AgentError, load_agent

            try:
                self._agent = load_agent(self.out / "plan" / "agent", self.cfg)
            except AgentError as exc:
                raise StageError(f"{exc} (stage cnmp builds it)") from None
        return self._agent

    def run(self, stages) -> None:
        for name in stages:
            if self.state.get(name, {}).get("done"):
                print(f"[reproduce] {name}: done earlier ({self.state[name]['seconds']:.0f} s)")
                continue
            if name != "collect" and not (self.data / "manifest.json").exists():
                done = self.state.get("collect", {}).get("done")
                raise StageError(
                    f"stage {name} needs the dataset {self.data}, which is missing"
                    + (
                        " although stages.json marks collect done (a folder of committed "
                        "results holds no data): reproduce into another --out"
                        if done
                        else ": run the collect stage first"
                    )
                )
            print(f"[reproduce] {name} ...", flush=True)
            t0 = time.perf_counter()
            extra = getattr(self, f"stage_{name}")() or {}
            self.state[name] = {"done": True, "seconds": time.perf_counter() - t0, **extra}
            _write_json(self.state_path, self.state)
            print(f"[reproduce] {name}: {self.state[name]['seconds']:.0f} s", flush=True)

    def stage_collect(self):
        from symjax.data.collect import collect

        collect(self.cfg, self.data, progress=self.progress)

    def stage_train(self):
        from symjax.stages.table1 import main

        main(self.cfg, self.data, self.out / "train", progress=self.progress)

    def stage_cnmp(self):
        from symjax.stages.cnmp import main
        from symjax.train.loop import TrainingError, train_variant

        c, ds = self.cfg, self.dataset()
        try:
            trained = train_variant(
                c, ds, "ours", self.out / "train" / "ours", seeds=c.train.seeds, load_only=True
            )
        except TrainingError as exc:
            raise StageError(str(exc)) from None
        _, self._agent = main(c, ds, trained, self.out / "plan", self.backend, self.progress)

    def stage_tasks(self):
        from symjax.stages.table2 import main

        t0 = time.perf_counter()
        res = main(self.cfg, self.agent(), self.out / "plan", self.backend, self.progress)
        return {"plan_s": res["planner"]["total_s"], "tasks_s": time.perf_counter() - t0}

    def stage_oracle(self):
        from symjax.stages.oracle import main

        main(self.cfg, self.dataset(), self.agent(), self.out / "plan", self.backend, self.progress)

    def stage_fewshot(self):
        from symjax.stages.table3 import main

        main(self.cfg, self.agent(), self.out / "plan", self.backend, progress=self.progress)

    def stage_baseline(self):
        from symjax.stages.baseline import main

        main(
            self.cfg,
            self.data,
            self.out / "baseline",
            objects=list(self.cfg.plan.novel_objects),
            backend=self.backend,
            progress=self.progress,
        )

    def stage_ablation(self):
        from symjax.stages.ablation import main

        main(
            self.cfg,
            self.dataset(),
            self.out / "ablation",
            self.backend,
            progress=self.progress,
            reuse={self.cfg.model.s_a: self.agent()},
        )

    def stage_videos(self):
        from symjax.render import render_videos

        objs = ["cube"] if "cube" in self.cfg.plan.task_objects else self.cfg.plan.task_objects[:1]
        paths = render_videos(self.cfg, self.agent(), objs, (1, 2), 1, self.out)
        return {"videos": [str(Path(p).relative_to(self.out)) for p in paths]}


def reproduce(
    cfg: Config,
    out: str | Path,
    backend: str = "auto",
    stages=None,
    progress: bool = True,
) -> dict:
    """Run `stages` (default: all, in order) into out/, then assemble results.json and
    report.md from every finished stage. -> the assembled results."""
    from symjax.sim.backends import resolve_backend
    from symjax.stages.report import assemble

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stages = list(stages or STAGES)
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise StageError(f"unknown stage(s) {unknown}: choose from {', '.join(STAGES)}")
    backend = resolve_backend(backend)
    cfg = dataclasses.replace(cfg, collect=dataclasses.replace(cfg.collect, backend=backend))
    _check_config(cfg, out)
    t0 = time.perf_counter()
    Runner(cfg, out, backend, progress).run([s for s in STAGES if s in stages])
    results = assemble(cfg, out)
    print(f"[reproduce] report: {out / 'report.md'} ({time.perf_counter() - t0:.0f} s this call)")
    return results


def copy_figures(out: Path) -> list[str]:
    """Every stage's PNGs into out/figures/ (prefixed by the stage when two share a name)."""
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    names = []
    for sub in ("train", "plan", "baseline", "ablation"):
        for png in sorted((out / sub).rglob("*.png")):
            name = png.name if png.name not in names else f"{sub}_{png.name}"
            shutil.copyfile(png, figs / name)
            names.append(name)
    return names
