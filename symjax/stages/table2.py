"""Table II: Task 1 (reposition) error and Task 2 (stack) success per seen object, ours, beside the
paper's numbers. The agent of the run (library and CNMP, loaded) plans and executes every test on
the physics backend.

Stage `tasks` of `symjax reproduce`.
Paper (ours): Task 1 error cube 4.49, block_x 4.78, block_y 5.82, block_z 5.17 cm;
Task 2 success cube 55, block_x 40, block_y 45, block_z 70 %.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from symjax.act.records import with_method
from symjax.act.run_tasks import object_symbol, run_stage
from symjax.config import Config
from symjax.io import write_json, write_jsonl
from symjax.stages import paper
from symjax.stages.results import TaskTable

TESTS = "tests.jsonl"  # every test's record (act.records), beside results.json


def main(
    cfg: Config,
    agent,
    out: str | Path,
    backend: str = "auto",
    progress: bool = False,
    batching: str = "stage",
) -> dict:
    """Tasks 1 and 2 on every task object with the loaded `agent` -> out/results.json
    (`progress`: a bar over the tests; `batching`: run_tasks.run_specs', "stage": every test
    of every object steps together)."""
    out = Path(out)
    table, detail, records = TaskTable(), {}, []
    plan_ms, expansions = [], []
    objs = cfg.plan.task_objects
    agents = [
        (o, object_symbol(agent.trained, o, cfg), agent.library, agent.controller) for o in objs
    ]
    results = run_stage(cfg, agents, backend, progress=progress, batching=batching)
    for (obj, z_o, _, _), r in zip(agents, results, strict=True):
        table.add(obj, "ours", r)
        records += with_method(r["records"], "ours")
        plan_ms += r["plan_ms"]
        expansions += [e.plan.expansions for eps in r["episodes"].values() for e in eps]
        detail[obj] = {
            "z_o": z_o,
            "task1_reached_in_plan": [bool(e.plan.reached or e.replans) for e in r["episodes"][1]],
            "mean_replans": float(np.mean(r["replans"])),
            "plan_ms_median": float(np.median(r["plan_ms"])) if r["plan_ms"] else None,
        }
    res = {
        "schema_version": 1,
        "preset": cfg.preset,
        **table.to_json(),
        "paper": {
            "task1_error_cm": paper.table(paper.TASK1_CM["ours"], paper.SEEN),
            "task2_success_pct": paper.table(paper.TASK2_PCT["ours"], paper.SEEN),
            "diffusion_policy": {
                "task1_error_cm": paper.table(paper.TASK1_CM["diffusion_policy"], paper.SEEN),
                "task2_success_pct": paper.table(paper.TASK2_PCT["diffusion_policy"], paper.SEEN),
            },
        },
        "tests_per_object": cfg.plan.tests_per_object,
        "runs": cfg.plan.runs,
        "detail": detail,
        "planner": {
            "median_ms": float(np.median(plan_ms)),
            "p95_ms": float(np.percentile(plan_ms, 95)),
            "expansions_median": float(np.median(expansions)),
            "total_s": float(np.sum(plan_ms) / 1000),
        },
    }
    write_jsonl(out / TESTS, records)
    write_json(out / "results.json", res)
    return res
