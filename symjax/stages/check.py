"""Check a `symjax reproduce` results.json (docs/architecture.md): keys, types, value ranges.

`symjax check RESULTS [--acts]` exits 1 listing the problems; --acts also checks that the run's
agent reaches its goals.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from symjax.stages.oracle import METHODS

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


def _finite(vals) -> bool:
    return all(isinstance(v, int | float) and math.isfinite(v) for v in vals)


def _interval_problems(where: str, d: dict, bounded: bool, hi: float) -> list[str]:
    """The optional n, ci95 and empty_plans of a summary: a count, an interval around the mean
    (inside [0, hi] when `bounded`, as a Wilson interval is), a count of at most n tests."""
    out = []
    n = d.get("n")
    if "n" in d and not (isinstance(n, int) and n >= 1):
        out.append(f"{where}.n = {n!r} is no test count")
    if "ci95" in d:
        ci = d["ci95"]
        if not (isinstance(ci, list) and len(ci) == 2 and _finite(ci)):
            return out + [f"{where}.ci95 = {ci!r} is no [lo, hi]"]
        tol = 1e-6 * max(1.0, abs(d["mean"]))
        if not ci[0] - tol <= d["mean"] <= ci[1] + tol:
            out.append(f"{where}.ci95 = {ci} does not hold the mean {d['mean']}")
        if bounded and not 0 <= ci[0] <= ci[1] <= hi:
            out.append(f"{where}.ci95 = {ci} outside [0, {hi}]")
    if "empty_plans" in d:
        k = d["empty_plans"]
        if not (isinstance(k, int) and 0 <= k <= (n if isinstance(n, int) else k)):
            out.append(f"{where}.empty_plans = {k!r} is no count of at most n = {n} tests")
    return out


def _summary_problems(where: str, d, lo: float, hi: float, bounded: bool = False) -> list[str]:
    """{mean, std, runs} with values in [lo, hi], plus the optional interval keys."""
    if not isinstance(d, dict) or not {"mean", "std", "runs"} <= set(d):
        return [f"{where}: expected {{mean, std, runs}}, got {d!r}"]
    vals = [d["mean"], d["std"], *d["runs"]]
    if not _finite(vals):
        return [f"{where}: non-finite values {vals}"]
    bad = [v for v in [d["mean"], *d["runs"]] if not lo <= v <= hi]
    out = [f"{where}: {bad} outside [{lo}, {hi}]"] if bad else []
    out += [f"{where}: negative std"] if d["std"] < 0 else []
    return out + _interval_problems(where, d, bounded, hi)


def _task_tables(where: str, tables: dict, methods) -> list[str]:
    """{task1_error_cm | task2_success_pct: {object: {method: summary}}} (methods: those allowed,
    None for a table without methods, {object: summary})."""
    out = []
    for key, hi in (("task1_error_cm", 500.0), ("task2_success_pct", 100.0)):
        for obj, entry in tables.get(key, {}).items():
            rows = {"": entry} if methods is None else entry
            for m, d in rows.items():
                if methods is not None and m not in methods:
                    out.append(f"{where}{key}.{obj}: unknown method {m!r}")
                name = f"{where}{key}.{obj}" + (f".{m}" if m else "")
                out += _summary_problems(name, d, 0.0, hi, bounded=key == "task2_success_pct")
    return out


def problems(res: dict, full: bool = True) -> list[str]:
    """Every way `res` breaks the schema (empty when it is fine). full: all stages ran."""
    out = [f"missing key {k!r}" for k in REQUIRED + (FULL_RUN if full else ()) if k not in res]
    if res.get("schema_version") != 1:
        out.append(f"schema_version {res.get('schema_version')!r} != 1")
    for v, d in res.get("effect_error_cm", {}).items():
        out += _summary_problems(f"effect_error_cm.{v}", d, 0.0, 100.0)
    for v, p in res.get("effect_error_pvalues", {}).items():
        if not 0 <= p <= 1:
            out.append(f"effect_error_pvalues.{v} = {p} is no probability")
    out += _task_tables("", res, ("ours", "diffusion_policy", "visual"))
    out += _task_tables("oracle_ceiling_stats.", res.get("oracle_ceiling_stats", {}), METHODS)
    out += _task_tables("do_nothing.", res.get("do_nothing", {}), None)
    for task, objs in res.get("task_pvalues", {}).items():
        out += [f"task_pvalues.{task}.{o} = {p}" for o, p in objs.items() if not 0 <= p <= 1]
    for s, d in res.get("bit_ablation", {}).items():
        if not s.isdigit() or not d.get("plan_time_ms", -1) >= 0:
            out.append(f"bit_ablation.{s}: bad entry {d}")
        out += [
            f"bit_ablation.{s}.{o} = {e}"
            for o, e in d.get("task1_error_cm", {}).items()
            if not 0 <= e <= 500
        ]
    for obj, f in res.get("fewshot", {}).items():
        keys = (
            "effect_symbol",
            "visual_symbol",
            "nearest_seen_by_effect",
            "nearest_seen_by_visual",
        )
        out += [f"fewshot.{obj}: missing {k}" for k in keys if k not in f]
    p = res.get("planner", {})
    if p and not 0 < p.get("median_ms", -1) <= p.get("p95_ms", -1):
        out.append(f"planner: median/p95 inconsistent {p}")
    t = res.get("timing_s", {})
    out += [f"timing_s.{k} = {v}" for k, v in t.items() if not (math.isfinite(v) and v >= 0)]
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
