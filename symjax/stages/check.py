"""Check a `symjax reproduce` results.json (docs/architecture.md): keys, types, value ranges.

`symjax check RESULTS [--acts]` exits 1 listing the problems; --acts also checks that the run's
agent reaches its goals.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from symjax.stages.results import METHODS, ORACLE_METHODS, table_problems
from symjax.stages.schema import ablation_problems, cnmp_problems, effect_problems

REQUIRED = ("schema_version", "preset", "backend", "device", "timing_s")
FULL_RUN = (
    "effect_error_cm",
    "effect_error_pvalues",
    "task1_error_cm",
    "task2_success_pct",
    "bit_ablation",
    "fewshot",
    "planner",
)


def problems(res: dict, full: bool = True) -> list[str]:
    """Every way `res` breaks the schema (empty when it is fine). full: all stages ran."""
    out = [f"missing key {k!r}" for k in REQUIRED + (FULL_RUN if full else ()) if k not in res]
    if res.get("schema_version") != 1:
        out.append(f"schema_version {res.get('schema_version')!r} != 1")
    out += effect_problems(res)
    out += table_problems("", res, METHODS)
    out += table_problems(
        "oracle_ceiling_stats.", res.get("oracle_ceiling_stats", {}), ORACLE_METHODS
    )
    out += table_problems("do_nothing.", res.get("do_nothing", {}), None)
    for task, objs in res.get("task_pvalues", {}).items():
        out += [f"task_pvalues.{task}.{o} = {p}" for o, p in objs.items() if not 0 <= p <= 1]
    out += ablation_problems(res.get("bit_ablation", {}))
    if "cnmp" in res:
        out += cnmp_problems(res["cnmp"])
    for obj, f in res.get("fewshot", {}).items():
        keys = (
            "effect_symbol",
            "visual_symbol",
            "nearest_seen_by_effect",
            "nearest_seen_by_visual",
        )
        out += [f"fewshot.{obj}: missing {k}" for k in keys if k not in f]
    out += outcome_problems(res.get("task2_outcomes", {}))
    p = res.get("planner", {})
    if p and not 0 < p.get("median_ms", -1) <= p.get("p95_ms", -1):
        out.append(f"planner: median/p95 inconsistent {p}")
    t = res.get("timing_s", {})
    out += [f"timing_s.{k} = {v}" for k, v in t.items() if not (math.isfinite(v) and v >= 0)]
    return out


def outcome_problems(section) -> list[str]:
    """Task 2 outcome counts (stages/outcomes.py) that are not the known classes summing to n."""
    from symjax.stages.outcomes import OUTCOMES  # numpy only

    out = []
    for m, objs in section.items() if isinstance(section, dict) else [("", section)]:
        for o, d in objs.items() if isinstance(objs, dict) else [("", objs)]:
            where = f"task2_outcomes.{m}.{o}"
            if not isinstance(d, dict) or not isinstance(d.get("outcomes"), dict):
                out.append(f"{where}: not {{n, outcomes, last_step_miss_cm}}")
                continue
            counts, n = d["outcomes"], d.get("n")
            bad = [c for c, k in counts.items() if c not in OUTCOMES or type(k) is not int or k < 0]
            miss = d.get("last_step_miss_cm")
            if bad or type(n) is not int or sum(counts.values()) != n:
                out.append(f"{where}: outcome counts {counts} do not sum to n = {n!r}")
            if miss is not None and not (type(miss) in (int, float) and miss >= 0):
                out.append(f"{where}.last_step_miss_cm = {miss!r}")
    return out


# `--acts`: the agent of a quick or paper run reaches its goals (Task 1 error far below the 25-45 cm
# start-goal distance of the tests) and stacks some of the cube's tests
ACTS_TASK1_CM = {"cube": 12.0, "block_x": 12.0, "block_y": 12.0}
ACTS_TASK2_PCT = {"cube": 10.0}


def acting_problems(res: dict) -> list[str]:
    """Where the run's own agent (method "ours") misses the ACTS_* bounds."""
    out = []
    for key, bounds, ok in (
        ("task1_error_cm", ACTS_TASK1_CM, lambda v, b: v <= b),
        ("task2_success_pct", ACTS_TASK2_PCT, lambda v, b: v >= b),
    ):
        for obj, bound in bounds.items():
            ours = res.get(key, {}).get(obj, {}).get("ours")
            if ours is None:
                out.append(f"{key}.{obj}.ours: missing")
            elif not ok(ours["mean"], bound):
                out.append(f"{key}.{obj}.ours = {ours['mean']:.2f}, the bound is {bound}")
    return out


def main(path: str | Path, full: bool = True, acts: bool = False) -> list[str]:
    """Every problem of the results file at `path` (ValueError when it is missing or no JSON)."""
    try:
        res = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON ({exc})") from None
    return problems(res, full) + (acting_problems(res) if acts else [])
