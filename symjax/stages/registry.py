"""The stages of a reproduction, one function each taking a Run; `reproduce` and the CLI's
single-stage commands both call them from STAGES."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from symjax.data.collect import collect as collect_data
from symjax.fingerprint import require
from symjax.render import render_videos
from symjax.stages import ORDER, ablation, baseline, cnmp, oracle, table1, table2, table3
from symjax.stages.run import Run, StageError
from symjax.train.loop import TrainingError, train_variant


@dataclasses.dataclass(frozen=True)
class Stage:
    """name; run(Run) -> the stage's results; record(results, seconds) -> what stages.json keeps
    of them beside `done` and `seconds`; needs_data: refused while the dataset is missing."""

    name: str
    run: Callable[[Run], dict]
    record: Callable[[dict, float], dict] = lambda res, seconds: {}
    needs_data: bool = True


def collect(run: Run) -> dict:
    """Random exploration of the seen objects -> data/ (the manifest)."""
    return collect_data(run.cfg, run.data, progress=run.progress)


def train(run: Run) -> dict:
    """Table I: every variant x seed on data/ -> train/."""
    return table1.main(
        run.cfg, run.data, run.train, variants=run.variants, seeds=run.seeds,
        progress=run.progress,
    )  # fmt: skip


def build_agent(run: Run) -> dict:
    """The agent of the finished `ours` run's seed of lowest validation loss in train/ ->
    plan/agent and plan/cnmp_results.json."""
    ds, cfg = run.dataset(), run.cfg
    require(run.train, run.fingerprint("model", "train"))
    try:
        trained = train_variant(
            cfg,
            ds,
            "ours",
            run.train / "ours",
            seeds=cfg.train.seeds,
            progress=run.progress,
            load_only=True,
        )
    except TrainingError as exc:
        raise StageError(str(exc)) from None
    res, agent = cnmp.main(cfg, ds, trained, run.plan, run.backend, run.progress)
    run.keep_agent(agent)
    return res


def tasks(run: Run) -> dict:
    """Table II with the run's agent -> plan/results.json."""
    return table2.main(run.cfg, run.agent(), run.plan, run.backend, run.progress)


def oracle_rows(run: Run) -> dict:
    """The planning ceiling -> plan/oracle_results.json."""
    return oracle.main(run.cfg, run.dataset(), run.agent(), run.plan, run.backend, run.progress)


def fewshot(run: Run) -> dict:
    """Table III -> plan/fewshot_results.json, plan/figures/."""
    return table3.main(run.cfg, run.agent(), run.plan, run.backend, progress=run.progress)


def diffusion_policy(run: Run) -> dict:
    """The Diffusion Policy baseline -> baseline/."""
    objs = run.baseline_objects
    objs = run.cfg.plan.novel_objects if objs is None else objs
    return baseline.main(
        run.cfg, run.data, run.baseline, objects=list(objs), backend=run.backend,
        progress=run.progress,
    )  # fmt: skip


def bit_ablation(run: Run) -> dict:
    """Action bits s_a in {4, 5, 6}, the run's agent for its own s_a -> ablation/."""
    reuse = {run.cfg.model.s_a: run.agent()}
    return ablation.main(
        run.cfg, run.dataset(), run.ablation, run.backend, progress=run.progress, reuse=reuse
    )


def videos(run: Run) -> dict:
    """GIFs of planned executions -> videos/ (none without OpenGL)."""
    objs = run.cfg.plan.task_objects
    objs = ["cube"] if "cube" in objs else objs[:1]
    paths = render_videos(run.cfg, run.agent(), objs, (1, 2), 1, run.out)
    return {"videos": [str(Path(p).relative_to(run.out)) for p in paths]}


def _tasks_record(res: dict, seconds: float) -> dict:
    return {"plan_s": res["planner"]["total_s"], "tasks_s": seconds}


STAGES: dict[str, Stage] = {
    s.name: s
    for s in (
        Stage("collect", collect, needs_data=False),
        Stage("train", train),
        Stage("cnmp", build_agent),
        Stage("tasks", tasks, record=_tasks_record),
        Stage("oracle", oracle_rows),
        Stage("fewshot", fewshot),
        Stage("baseline", diffusion_policy),
        Stage("ablation", bit_ablation),
        Stage("videos", videos, record=lambda res, seconds: res),
    )
}
assert tuple(STAGES) == ORDER, "symjax.stages.ORDER lists the stages of STAGES in order"
