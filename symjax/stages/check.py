"""Check a `symjax reproduce` results.json (docs/architecture.md): keys, types, value ranges.

`symjax check RESULTS [--acts]` exits 1 listing the problems; --acts also checks that the run's
agent reaches its goals.
"""

from __future__ import annotations

import json
from pathlib import Path

from symjax.config import PRESETS, Config, from_dict, get_config
from symjax.stages.results import METHODS, ORACLE_METHODS, TASKS, table_problems
from symjax.stages.schema import _count, _number, ablation_problems, cnmp_problems, effect_problems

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
# keys whose value is a section {...} (a list or a number there is reported, not read)
SECTIONS = FULL_RUN + ("timing_s", "cnmp", "do_nothing", "oracle_ceiling_stats", "task_pvalues",
                       "task2_outcomes", "effect_mae_cm", "per_seed")  # fmt: skip


def problems(res, full: bool = True, cfg: Config | None = None) -> list[str]:
    """Every way `res` breaks the schema (empty when it is fine): types before values, values
    against each other (a mean of its runs), then ranges. full: all stages ran; cfg: the config
    the run was made with, whose counts (seeds, runs, tests) the summaries must have."""
    if not isinstance(res, dict):
        return [f"results: expected a JSON object {{key: section}}, got {_short(res)}"]
    out = [f"missing key {k!r}" for k in REQUIRED + (FULL_RUN if full else ()) if k not in res]
    if res.get("schema_version") != 1:
        out.append(f"schema_version {res.get('schema_version')!r} != 1")
    sections = {k: res[k] for k in SECTIONS if k in res and not isinstance(res[k], dict)}
    out += [f"{k}: expected a section {{...}}, got {_short(v)}" for k, v in sections.items()]
    res = {k: v for k, v in res.items() if k not in sections}  # the rest: checked below
    out += effect_problems(res)
    out += table_problems("", res, METHODS)
    out += table_problems(
        "oracle_ceiling_stats.", res.get("oracle_ceiling_stats", {}), ORACLE_METHODS
    )
    out += table_problems("do_nothing.", res.get("do_nothing", {}), None)
    for task, objs in res.get("task_pvalues", {}).items():
        if not isinstance(objs, dict):
            out.append(f"task_pvalues.{task}: expected {{object: p}}, got {_short(objs)}")
            continue
        out += [f"task_pvalues.{task}.{o} = {_short(p)} is no probability"
                for o, p in objs.items() if not (_number(p) and 0 <= p <= 1)]  # fmt: skip
    out += ablation_problems(res.get("bit_ablation", {}))
    if "cnmp" in res:
        out += cnmp_problems(res["cnmp"])
    keys = ("effect_symbol", "visual_symbol", "nearest_seen_by_effect", "nearest_seen_by_visual")
    for obj, f in res.get("fewshot", {}).items():
        if not isinstance(f, dict):
            out.append(f"fewshot.{obj}: expected {{effect_symbol, ...}}, got {_short(f)}")
            continue
        out += [f"fewshot.{obj}: missing {k}" for k in keys if k not in f]
    out += outcome_problems(res.get("task2_outcomes", {}))
    p = res.get("planner", {})
    times = (p.get("median_ms"), p.get("p95_ms"))
    if p and not (all(_number(t) for t in times) and 0 < times[0] <= times[1]):
        out.append(f"planner: median/p95 inconsistent {p}")
    t = res.get("timing_s", {})
    out += [f"timing_s.{k} = {_short(v)}" for k, v in t.items() if not (_number(v) and v >= 0)]
    preset = res.get("preset")
    if "preset" in res and not (isinstance(preset, str) and preset in PRESETS):
        out.append(f"preset {_short(preset)} is none of {', '.join(PRESETS)}")
    return out + (count_problems(res, cfg) if cfg is not None else [])


def _short(x) -> str:
    """repr of a value, cut to one readable line."""
    r = repr(x)
    return r if len(r) <= 80 else r[:77] + "..."


def _summaries(res: dict):
    """(name, summary, simulator row?) of every task-table summary with a list of runs."""
    for prefix, tables in (("", res), ("oracle_ceiling_stats.", res.get("oracle_ceiling_stats")),
                           ("do_nothing.", res.get("do_nothing"))):  # fmt: skip
        for _, key, _ in TASKS:
            entries = tables.get(key) if isinstance(tables, dict) else None
            for obj, entry in entries.items() if isinstance(entries, dict) else ():
                rows = {"": entry} if prefix == "do_nothing." else entry
                for m, d in rows.items() if isinstance(rows, dict) else ():
                    if isinstance(d, dict) and isinstance(d.get("runs"), list):
                        yield f"{prefix}{key}.{obj}" + (f".{m}" if m else ""), d, m == "simulator"


def count_problems(res: dict, cfg: Config) -> list[str]:
    """Run and test counts of the summaries against cfg: Table I over train.seeds; each task
    row over plan.runs runs of plan.tests_per_object tests, the simulator ceiling one run of
    min(ceiling.tests, plan.tests_per_object)."""
    runs, tests, seeds = cfg.plan.runs, cfg.plan.tests_per_object, list(cfg.train.seeds)
    out = []
    for key in ("effect_error_cm", "effect_mae_cm"):
        entries = res.get(key)
        for v, d in entries.items() if isinstance(entries, dict) else ():
            k = len(d["runs"]) if isinstance(d, dict) and isinstance(d.get("runs"), list) else None
            if k is not None and k != len(seeds):
                out.append(f"{key}.{v}: {k} runs, the {cfg.preset} config trains "
                           f"{len(seeds)} seed(s) (train.seeds = {seeds})")  # fmt: skip
    for name, d, simulator in _summaries(res):
        want_runs, per_run = (1, min(cfg.ceiling.tests, tests)) if simulator else (runs, tests)
        if len(d["runs"]) != want_runs:
            what = "one run (the simulator ceiling)" if simulator else f"{runs} (plan.runs)"
            out.append(f"{name}: {len(d['runs'])} runs, the {cfg.preset} config runs {what}")
        elif "n" in d and d["n"] != want_runs * per_run:
            out.append(
                f"{name}.n = {_short(d['n'])}, the {cfg.preset} config runs "
                f"{want_runs * per_run} tests ({want_runs} run(s) of {per_run})"
            )
    return out


def run_config(path: Path, res) -> Config | None:
    """The config a results file's run was made with: the config.json beside it (when it is of
    the file's preset and reads as a config), else the preset's; None for neither."""
    preset = res.get("preset") if isinstance(res, dict) else None
    if not (isinstance(preset, str) and preset in PRESETS):
        return None
    try:
        d = json.loads((path.parent / "config.json").read_text())
        cfg = from_dict(d) if isinstance(d, dict) and d.get("preset") == preset else None
    except (OSError, ValueError, TypeError, AttributeError):
        cfg = None
    counts = (cfg.plan.runs, cfg.plan.tests_per_object, cfg.ceiling.tests) if cfg else ()
    seeds = cfg.train.seeds if cfg else None
    if not (counts and all(_count(c) and c >= 1 for c in counts) and isinstance(seeds, tuple)):
        return get_config(preset)
    return cfg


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
            ours = res.get(key)
            for k in (obj, "ours"):
                ours = ours.get(k) if isinstance(ours, dict) else None
            mean = ours.get("mean") if isinstance(ours, dict) else None
            if ours is None:
                out.append(f"{key}.{obj}.ours: missing")
            elif not _number(mean):
                out.append(f"{key}.{obj}.ours: no mean to hold to the bound {bound}")
            elif not ok(mean, bound):
                out.append(f"{key}.{obj}.ours = {mean:.2f}, the bound is {bound}")
    return out


def main(path: str | Path, full: bool = True, acts: bool = False) -> list[str]:
    """Every problem of the results file at `path`, its counts held to the config of its run
    (run_config); ValueError when it is missing or no JSON."""
    path = Path(path)
    try:
        res = json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not JSON (not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON ({exc})") from None
    except RecursionError:
        raise ValueError(f"{path} nests too deep to be a results.json") from None
    found = problems(res, full, run_config(path, res))
    return found + (acting_problems(res) if acts and isinstance(res, dict) else [])
