"""The task tables every evaluation stage writes and the report and `check` read: one schema.

A stage's Task 1 / Task 2 results, per object and method:
  task1_error_cm / task2_success_pct  {object: {method: summary}}, summary = {mean, std, runs}
                                      over runs (+ n, ci95 over the tests; empty_plans)
  per_test    {"task1" | "task2": {object: {method: [runs][tests]}}}  errors (cm, 3 decimals)
              or successes (bool), for intervals and paired tests
  empty_plans {"task1" | "task2": {object: {method: [runs]}}}  tests whose plan was empty
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from symjax.stages.stats import error_interval, success_interval, summary

# (per-test key, table key, the largest valid value): Task 1 error in cm, Task 2 success in %
TASKS = (("task1", "task1_error_cm", 500.0), ("task2", "task2_success_pct", 100.0))
TABLE_KEYS = tuple(key for _, key, _ in TASKS)
METHODS = ("ours", "diffusion_policy", "visual", "dp_lowdim")  # the methods of Tables II and III
ORACLE_METHODS = ("ik", "oracle", "simulator")  # the planning ceiling's rows (stages/oracle.py)


def _nested() -> dict:
    return {task: {} for task, _, _ in TASKS}


@dataclasses.dataclass
class TaskTable:
    """Task 1 / Task 2 results of some methods on some objects (the module docstring's layout):
    tables {table key: {object: {method: summary}}}, per_test and empty as written."""

    tables: dict = dataclasses.field(default_factory=lambda: {k: {} for k in TABLE_KEYS})
    per_test: dict = dataclasses.field(default_factory=_nested)
    empty: dict = dataclasses.field(default_factory=_nested)

    def add(self, obj: str, method: str, r: dict) -> None:
        """Put in one method's runs on `obj`: r = {"task1_errors_cm": [runs, n], "task2_success":
        [runs, n] bool, optional "task1_steps" / "task2_steps": [runs, n] steps executed (0: the
        plan was empty)} (`run_tests`' result; a task's keys may be absent)."""
        for (task, key, _), values, scale in zip(
            TASKS, ("task1_errors_cm", "task2_success"), (1.0, 100.0), strict=True
        ):
            if values not in r:
                continue
            v = np.asarray(r[values])
            self.tables[key].setdefault(obj, {})[method] = summary(scale * v.mean(axis=1))
            saved = v.round(3).tolist() if task == "task1" else v.astype(bool).tolist()
            self.per_test[task].setdefault(obj, {})[method] = saved
            if f"{task}_steps" in r:
                counts = (np.asarray(r[f"{task}_steps"]) == 0).sum(axis=1).tolist()
                self.empty[task].setdefault(obj, {})[method] = counts

    def methods(self) -> list[str]:
        return list(dict.fromkeys(m for t in self.tables.values() for ms in t.values() for m in ms))

    def annotated(self) -> dict:
        """The tables with each summary's 95 % interval over its tests (n, ci95: Student t for
        Task 1, Wilson for Task 2, from per_test) and, where recorded, empty_plans."""
        out = {}
        for task, key, _ in TASKS:
            out[key] = {}
            for obj, methods in self.tables[key].items():
                out[key][obj] = {}
                for m, d in methods.items():
                    d = dict(d)
                    values = self.per_test[task].get(obj, {}).get(m)
                    if values is not None and np.size(values):
                        interval = error_interval if task == "task1" else success_interval
                        d.update(interval(values))
                    counts = self.empty[task].get(obj, {}).get(m)
                    if counts is not None:
                        d["empty_plans"] = int(np.sum(counts))
                    out[key][obj][m] = d
        return out

    def to_json(self) -> dict:
        """The four keys of the layout, the tables annotated."""
        return self.annotated() | {"per_test": self.per_test, "empty_plans": self.empty}

    @classmethod
    def from_json(cls, d: dict | None) -> TaskTable:
        """The task tables of a stage's results file (None or a file without them: empty)."""
        d = d or {}
        t = cls()
        for task, key, _ in TASKS:
            for obj, methods in (d.get(key) or {}).items():
                t.tables[key].setdefault(obj, {}).update(methods)
            for field, dest in (("per_test", t.per_test), ("empty_plans", t.empty)):
                for obj, methods in ((d.get(field) or {}).get(task) or {}).items():
                    dest[task].setdefault(obj, {}).update(methods)
        return t

    def update(self, other: TaskTable) -> TaskTable:
        """Put other's entries in (an object and method in both: other's)."""
        for key in TABLE_KEYS:
            for obj, methods in other.tables[key].items():
                self.tables[key].setdefault(obj, {}).update(methods)
        for mine, theirs in ((self.per_test, other.per_test), (self.empty, other.empty)):
            for task in mine:
                for obj, methods in theirs[task].items():
                    mine[task].setdefault(obj, {}).update(methods)
        return self

    @classmethod
    def merged(cls, sources) -> TaskTable:
        """One table of several stages' results files (None: a stage that did not run)."""
        t = cls()
        for src in sources:
            t.update(cls.from_json(src))
        return t


# --- validation: the schema above, as `symjax check` applies it ---------------------------------


def _finite(vals) -> bool:
    return all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in vals
    )


def _count(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _close(a: float, b: float) -> bool:
    """Equal up to float rounding: JSON keeps 17 digits, the stages compute in float64 (some
    from float32 values)."""
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)


def _interval_problems(where: str, d: dict, bounded: bool, hi: float) -> list[str]:
    """The optional n, ci95 and empty_plans of a summary: a count, an interval around the mean
    (inside [0, hi] when `bounded`, as a Wilson interval is), a count of at most n tests."""
    out = []
    n = d.get("n")
    if "n" in d and not (_count(n) and n >= 1):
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
        if not (_count(k) and 0 <= k <= (n if _count(n) else k)):
            out.append(f"{where}.empty_plans = {k!r} is no count of at most n = {n} tests")
    return out


def summary_problems(where: str, d, lo: float, hi: float, bounded: bool = False) -> list[str]:
    """{mean, std, runs}: numbers first, then the mean and std those of the runs (std over runs,
    ddof 1; 0 for one run, as stats.summary), then values in [lo, hi], then the optional
    interval keys."""
    if not isinstance(d, dict) or not {"mean", "std", "runs"} <= set(d):
        return [f"{where}: expected {{mean, std, runs}}, got {d!r}"]
    runs = d["runs"]
    if not isinstance(runs, list) or not runs:
        return [f"{where}.runs = {runs!r} is no list of run values"]
    out = [f"{where}.{k} = {d[k]!r} is no finite number" for k in ("mean", "std")
           if not _finite([d[k]])]  # fmt: skip
    if not _finite(runs):
        out.append(f"{where}.runs = {runs!r} holds values that are no finite numbers")
    if out:
        return out
    mean = math.fsum(runs) / len(runs)
    if not _close(d["mean"], mean):
        out.append(f"{where}.mean = {d['mean']!r} is not the mean of its runs {runs} ({mean:.6g})")
    std = float(np.std(runs, ddof=1)) if len(runs) > 1 else 0.0
    if d["std"] < 0:
        out.append(f"{where}: negative std")
    elif not _close(d["std"], std):
        out.append(f"{where}.std = {d['std']!r} is not the spread of its runs {runs} ({std:.6g})")
    if out:
        return out
    bad = [v for v in [d["mean"], *runs] if not lo <= v <= hi]
    out = [f"{where}: {bad} outside [{lo}, {hi}]"] if bad else []
    return out + _interval_problems(where, d, bounded, hi)


def table_problems(where: str, tables, methods) -> list[str]:
    """{task1_error_cm | task2_success_pct: {object: {method: summary}}} (methods: those allowed,
    None for a table without methods, {object: summary})."""
    if not isinstance(tables, dict):
        return [f"{where or 'results'}: expected a section, got {tables!r}"]
    out = []
    for _, key, hi in TASKS:
        entries = tables.get(key, {})
        if not isinstance(entries, dict):
            out.append(f"{where}{key}: expected {{object: ...}}, got {entries!r}")
            continue
        for obj, entry in entries.items():
            rows = {"": entry} if methods is None else entry
            if not isinstance(rows, dict):
                out.append(f"{where}{key}.{obj}: expected {{method: summary}}, got {rows!r}")
                continue
            for m, d in rows.items():
                if methods is not None and m not in methods:
                    out.append(f"{where}{key}.{obj}: unknown method {m!r}")
                name = f"{where}{key}.{obj}" + (f".{m}" if m else "")
                out += summary_problems(name, d, 0.0, hi, bounded=key == "task2_success_pct")
    return out
