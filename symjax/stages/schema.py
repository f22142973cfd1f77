"""Table I, the CNMP controller and the bit ablation: one schema each for stage, report and `check`.

  train/results.json                  TableOne (below); results.json keeps TableOne.section()
  train/<variant>/effect_errors.json  VariantErrors: one variant's finished runs
  plan/cnmp_results.json              CnmpResults; results.json "cnmp" is CnmpResults.section()
  ablation/results.json               BitAblation; results.json "bit_ablation" is its rows
The task tables have theirs in results.py. The *_problems functions check the sections of
results.json (and the same keys of the stage files) and name each broken value in one line.
"""

from __future__ import annotations

import dataclasses
import math

from symjax.stages.paper import EFFECT_ERROR_CM
from symjax.stages.results import TASKS, summary_problems
from symjax.stages.stats import t_interval

OPTIONAL = ("effect_mae_cm", "per_seed")  # absent from Table I files older than them
TASK1_MAX_CM = TASKS[0][2]


def seed_interval(d: dict) -> dict:
    """A Table I summary with n (seeds) and, from two seeds on, a Student-t interval over them
    (the stage keeps no per-sample errors)."""
    ci = t_interval(d["runs"])
    return d | {"n": len(d["runs"])} | ({"ci95": list(ci)} if ci else {})


@dataclasses.dataclass(frozen=True)
class TableOne:
    """train/results.json: effect_error_cm and effect_mae_cm {variant: {mean, std, runs[seed]}},
    effect_error_pvalues {variant: p} (paired t against ours), symbols {variant: symbol stats},
    per_seed {variant: [seed report]} (None in both where a file predates them), figures, the
    held-out test_rows and the seeds."""

    preset: str
    effect_error_cm: dict
    effect_error_pvalues: dict
    symbols: dict
    figures: list
    test_rows: int
    seeds: list
    effect_mae_cm: dict | None = None
    per_seed: dict | None = None
    paper_effect_error_cm: dict = dataclasses.field(default_factory=lambda: dict(EFFECT_ERROR_CM))
    schema_version: int = 1

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: v for k, v in d.items() if v is not None or k not in OPTIONAL}

    @classmethod
    def from_dict(cls, d: dict) -> TableOne:
        """A file's known keys (others, e.g. added by hand, are not carried)."""
        return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls) if f.name in d})

    def section(self) -> dict:
        """Table I's keys of results.json: the summaries with n and the interval over the seeds."""
        out = {
            "effect_error_cm": {v: seed_interval(d) for v, d in self.effect_error_cm.items()},
            "effect_error_pvalues": self.effect_error_pvalues,
        }
        if self.effect_mae_cm is not None:
            out["effect_mae_cm"] = {v: seed_interval(d) for v, d in self.effect_mae_cm.items()}
        if self.per_seed is not None:
            out["per_seed"] = self.per_seed
        return out


@dataclasses.dataclass(frozen=True)
class VariantErrors:
    """train/<variant>/effect_errors.json: one variant's held-out errors per seed (cm), its
    symbol stats and seed reports, and the seeds, so that a later call training other variants
    in the same folder finds it."""

    runs: list
    symbols: dict
    per_seed: list
    seeds: list

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)  # field order: the file is written unsorted

    @classmethod
    def from_dict(cls, d: dict) -> VariantErrors:
        return cls(d["runs"], d["symbols"], d.get("per_seed", []), d["seeds"])


@dataclasses.dataclass(frozen=True)
class CnmpResults:
    """plan/cnmp_results.json: the CNMP's held-out joint-trajectory error (rad) and the object's
    L1 position gap (cm, mean over time) after executing its trajectories, over `rows` tests."""

    trajectory_error_rad: float
    physical_effect_error_cm: float
    rows: int
    preset: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> CnmpResults:
        return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls)})

    def section(self) -> dict:
        """results.json's "cnmp": the two errors."""
        return {
            "trajectory_error_rad": self.trajectory_error_rad,
            "physical_effect_error_cm": self.physical_effect_error_cm,
        }


@dataclasses.dataclass(frozen=True)
class AblationRow:
    """One s_a of the ablation: Task 1 error per object (cm, mean over runs and tests) and the
    median planning time (ms)."""

    task1_error_cm: dict
    plan_time_ms: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class BitAblation:
    """ablation/results.json: bit_ablation {s_a: AblationRow} (keys as strings in JSON), figures."""

    rows: dict[int, AblationRow]
    figures: list = dataclasses.field(default_factory=list)

    def section(self) -> dict:
        """results.json's "bit_ablation": {"4": {task1_error_cm, plan_time_ms}, ...}."""
        return {str(s): r.to_dict() for s, r in self.rows.items()}

    def to_dict(self) -> dict:
        return {"bit_ablation": self.section(), "figures": self.figures}

    @classmethod
    def from_dict(cls, d: dict) -> BitAblation:
        rows = {int(s): AblationRow(**r) for s, r in d["bit_ablation"].items()}
        return cls(rows, d.get("figures", []))


# --- validation: the sections above, as `symjax check` applies it ------------------------------


def _number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _count(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def _seed_problems(where: str, d) -> list[str]:
    """One seed report (train/evaluate.py's seed_report): what the report prints of it."""
    if not isinstance(d, dict):
        return [f"{where}: expected a seed report, got {d!r}"]
    out = [] if _count(d.get("seed")) else [f"{where}.seed = {d.get('seed')!r} is no seed"]
    keys = ("effect_error_cm", "effect_mae_cm") if "effect_mae_cm" in d else ("effect_error_cm",)
    for key in keys:
        if not (_number(d.get(key)) and d[key] >= 0):
            out.append(f"{where}.{key} = {d.get(key)!r} is no error in cm")
    n = d.get("distinct_object_symbols")
    if not _count(n):
        out.append(f"{where}.distinct_object_symbols = {n!r} is no count")
    codes = d.get("action_codes_per_primitive")
    if not (isinstance(codes, dict) and all(_count(c) for c in codes.values())):
        out.append(f"{where}.action_codes_per_primitive = {codes!r} is no {{primitive: count}}")
    stage1 = d.get("stage1")
    if not (isinstance(stage1, dict) and isinstance(stage1.get("collapsed"), bool)):
        out.append(f"{where}.stage1 = {stage1!r} has no collapsed flag")
    return out


def effect_problems(res: dict) -> list[str]:
    """Table I's keys of a results file: effect_error_cm and effect_mae_cm summaries in
    [0, 100] cm with n the number of seeds, p-values in [0, 1], and per_seed: one report per
    seed of each variant, the same seeds for every variant (and the file's `seeds`, if any)."""
    out = []
    for key in ("effect_error_cm", "effect_mae_cm"):
        entries = res.get(key, {})
        if not isinstance(entries, dict):
            out.append(f"{key}: expected {{variant: summary}}, got {entries!r}")
            continue
        for v, d in entries.items():
            found = summary_problems(f"{key}.{v}", d, 0.0, 100.0)
            if not found and "n" in d and d["n"] != len(d["runs"]):
                found.append(f"{key}.{v}.n = {d['n']!r}, but {len(d['runs'])} seeds ran")
            out += found
    pvalues = res.get("effect_error_pvalues", {})
    if not isinstance(pvalues, dict):
        return out + [f"effect_error_pvalues: expected {{variant: p}}, got {pvalues!r}"]
    for v, p in pvalues.items():
        if not (_number(p) and 0 <= p <= 1):
            out.append(f"effect_error_pvalues.{v} = {p} is no probability")
    return out + _per_seed_problems(res)


def _per_seed_problems(res: dict) -> list[str]:
    per_seed = res.get("per_seed", {})
    if not isinstance(per_seed, dict):
        return [f"per_seed: expected {{variant: [seed report]}}, got {per_seed!r}"]
    out, first = [], None
    seeds = res.get("seeds")
    if "seeds" in res and not (isinstance(seeds, list) and all(_count(s) for s in seeds)):
        out.append(f"seeds = {seeds!r} is no list of seeds")
        seeds = None
    runs = res.get("effect_error_cm", {})
    for v, reports in per_seed.items():
        if not isinstance(reports, list):
            out.append(f"per_seed.{v}: expected [seed report], got {reports!r}")
            continue
        for i, d in enumerate(reports):
            out += _seed_problems(f"per_seed.{v}[{i}]", d)
        got = [d.get("seed") for d in reports if isinstance(d, dict)]
        if seeds is not None and got != seeds:
            out.append(f"per_seed.{v}: seeds {got}, the file's seeds are {seeds}")
        elif seeds is None and first is not None and got != first[1]:
            out.append(f"per_seed.{v}: seeds {got} differ from {first[0]}'s {first[1]}")
        first = first or (v, got)
        summary = runs.get(v) if isinstance(runs, dict) else None
        ran = summary.get("runs") if isinstance(summary, dict) else None
        if isinstance(ran, list) and len(ran) != len(reports):
            out.append(
                f"per_seed.{v}: {len(reports)} seed reports, effect_error_cm.{v} {len(ran)} runs"
            )
    return out


def cnmp_problems(c) -> list[str]:
    """results.json's "cnmp" (or a cnmp_results.json): the two errors, finite and not negative."""
    if not isinstance(c, dict):
        return [f"cnmp: expected {{trajectory_error_rad, physical_effect_error_cm}}, got {c!r}"]
    out = []
    for key, unit in (("trajectory_error_rad", "rad"), ("physical_effect_error_cm", "cm")):
        x = c.get(key)
        if not (_number(x) and x >= 0):
            out.append(f"cnmp.{key} = {x!r} is no error in {unit}")
    return out


def ablation_problems(ab, hi: float = TASK1_MAX_CM) -> list[str]:
    """results.json's "bit_ablation" {s_a: {task1_error_cm: {object: cm in [0, hi]},
    plan_time_ms >= 0}}, every s_a over the same objects (the report's table has one column
    per object)."""
    if not isinstance(ab, dict):
        return [f"bit_ablation: expected {{s_a: row}}, got {ab!r}"]
    out, first = [], None
    for s, d in ab.items():
        where = f"bit_ablation.{s}"
        if not s.isdigit():
            out.append(f"{where}: s_a {s!r} is no number of bits")
        if not (isinstance(d, dict) and isinstance(d.get("task1_error_cm"), dict)):
            want = "{task1_error_cm: {object: cm}, plan_time_ms}"
            out.append(f"{where}: expected {want}, got {d!r}")
            continue
        t = d.get("plan_time_ms")
        if not (_number(t) and t >= 0):
            out.append(f"{where}.plan_time_ms = {t!r} is no time")
        errors = d["task1_error_cm"]
        for o, e in errors.items():
            if not (_number(e) and 0 <= e <= hi):
                out.append(f"{where}.task1_error_cm.{o} = {e!r} outside [0, {hi}]")
        if first is not None and set(errors) != set(first[1]):
            out.append(
                f"{where}.task1_error_cm: objects {sorted(errors)} differ from "
                f"bit_ablation.{first[0]}'s {sorted(first[1])}"
            )
        first = first or (s, errors)
    return out
