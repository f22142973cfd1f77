"""`symjax bench stages`: wall time of the evaluation stages (tasks, oracle, fewshot) on an agent
under another preset's test counts (tests, runs, A* budget, simulator ceiling), e.g. a quick
agent doing the paper preset's evaluation work on a CPU; the stages' outputs are kept in a folder
of their own (`keep`) or a scratch one."""

from __future__ import annotations

import collections
import dataclasses
import os
import tempfile
import time
from pathlib import Path

STAGES = ("tasks", "oracle", "fewshot")
COUNT_FIELDS = ("tests_per_object", "runs", "max_expansions")  # of PlanConfig
TESTS = {"tasks": "tests.jsonl", "oracle": "oracle_tests.jsonl", "fewshot": "fewshot_tests.jsonl"}


class BenchError(ValueError):
    """A bench that cannot run as asked (e.g. a dataset the agent was not trained on)."""


def counted(cfg, counts: str):
    """cfg with the test counts of preset `counts`: its tests per object and task, runs, A*
    budget and simulator-ceiling section; the agent's objects, physics and rules stay."""
    from symjax.config import get_config

    ref = get_config(counts)
    plan = dataclasses.replace(cfg.plan, **{f: getattr(ref.plan, f) for f in COUNT_FIELDS})
    return dataclasses.replace(cfg, plan=plan, ceiling=ref.ceiling)


def _same_data(cfg, manifest: dict, where: Path) -> None:
    """Refuses a dataset collected under other sim or collect settings than the agent's."""
    mine = cfg.to_dict()
    theirs = manifest.get("config", {})
    for section in ("sim", "collect"):
        if theirs.get(section) != mine[section]:
            raise BenchError(
                f"{where} was collected with other {section} settings than the agent was "
                "trained on: give the agent's own dataset (--data)"
            )


def _episodes(path: Path) -> dict:
    """{method: test records} in a stage's tests JSONL."""
    from symjax.io import read_jsonl

    return dict(collections.Counter(r["method"] for r in read_jsonl(path))) if path.exists() else {}


def bench_stages(agent_dir: str | Path, data_dir: str | Path, counts: str = "paper",
                 backend: str = "cpu", stages=STAGES, progress: bool = False,
                 keep: str | Path | None = None) -> dict:  # fmt: skip
    """Each of `stages` once, in this process and in order, with the agent of `agent_dir` and
    the test counts of preset `counts`; the dataset (for the oracle rows) must be the agent's.
    keep: the folder the stages write their results and test records into (None: a scratch
    folder, removed after)."""
    from symjax.api import load
    from symjax.data.dataset import load_dataset
    from symjax.io import read_json
    from symjax.sim.engine_base import physics_totals
    from symjax.stages import oracle, table2, table3

    la = load(agent_dir)
    cfg = counted(la.cfg, counts)
    ds = load_dataset(data_dir) if "oracle" in stages else None
    if ds is not None:
        _same_data(la.cfg, ds.manifest, Path(data_dir))
    run = {
        "tasks": lambda out: table2.main(cfg, la.agent, out, backend, progress),
        "oracle": lambda out: oracle.main(cfg, ds, la.agent, out, backend, progress),
        "fewshot": lambda out: table3.main(cfg, la.agent, out, backend, progress=progress),
    }
    sealed = read_json(Path(agent_dir) / "agent.json").get("sha256")  # which agent it was
    res: dict = {"agent": str(agent_dir), "agent_sha256": sealed,
                 "agent_preset": la.cfg.preset, "counts": counts,
                 "backend": backend, "cpus": os.cpu_count(), "load_avg_1m": os.getloadavg()[0],
                 "plan": dataclasses.asdict(cfg.plan), "ceiling": dataclasses.asdict(cfg.ceiling),
                 "stages": {}}  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="symjax-bench-") as scratch:
        where = Path(keep) if keep is not None else Path(scratch)
        where.mkdir(parents=True, exist_ok=True)
        for name in stages:
            phys0, steps0 = physics_totals()
            t0 = time.perf_counter()
            run[name](where)
            seconds = time.perf_counter() - t0
            phys, steps = (b - a for a, b in zip((phys0, steps0), physics_totals(), strict=True))
            eps = _episodes(where / TESTS[name])
            res["stages"][name] = {"s": seconds, "episodes": eps, "physics_s": phys,
                                   "physics_steps": steps}  # fmt: skip
    res["total_s"] = sum(s["s"] for s in res["stages"].values())
    res["markdown"] = to_markdown(res)
    return res


def to_markdown(res: dict) -> str:
    lines = [
        f"### evaluation stages (`{res['agent_preset']}` agent, `{res['counts']}` test counts, "
        f"{res['backend']} physics, {res['cpus']} CPUs)",
        "",
        "| stage | episodes | s | episodes/s | physics s | physics steps/s |",
        "| --- | --- | ---: | ---: | ---: | ---: |",
    ]
    for name, s in res["stages"].items():
        n = sum(s["episodes"].values())
        per = ", ".join(f"{m} {k}" for m, k in s["episodes"].items())
        rate = s["physics_steps"] / s["physics_s"] if s["physics_s"] else 0.0
        lines.append(f"| {name} | {n} ({per}) | {s['s']:.0f} | {n / s['s']:.2f} | "
                     f"{s['physics_s']:.0f} | {rate:,.0f} |")  # fmt: skip
    lines += ["", f"Together {res['total_s'] / 60:.1f} minutes; 1-min load average at the start: "
              f"{res['load_avg_1m']:.1f}."]  # fmt: skip
    return "\n".join(lines)
