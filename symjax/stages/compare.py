"""Compare two `symjax reproduce` results.json of one preset: which numbers differ beyond their 95 %
intervals (docs/architecture.md, "Comparing two runs").

A number is a summary {mean, std, runs, n?, ci95?}. Its interval is its ci95 (over the tests of
all runs pooled) or, without one, the Student-t 95 % interval of the mean over its runs (two runs
or more); a single run without ci95 has none. Verdicts: "same" (means equal to 1e-9 relative),
"differs" (both intervals exist and do not overlap), "overlaps" (they do), "no interval" (the
means differ and a side has no interval: not judged), "only in A" / "only in B".
"""

from __future__ import annotations

import json
from pathlib import Path

from symjax.stages.stats import t_interval

# the summaries compared: (key, depth of the dict of summaries under it); e.g. task1_error_cm is
# {object: {method: summary}} (depth 2), effect_error_cm {variant: summary} (depth 1)
TABLES = (
    ("effect_error_cm", 1),
    ("task1_error_cm", 2),
    ("task2_success_pct", 2),
    ("do_nothing", 2),
    ("oracle_ceiling_stats", 3),
)
DIFFERS, OVERLAPS, SAME, NO_INTERVAL = "differs", "overlaps", "same", "no interval"
ONLY_A, ONLY_B = "only in A", "only in B"


class CompareError(ValueError):
    """Two files that cannot be compared (missing, not JSON, another preset): one line."""


def _is_summary(d) -> bool:
    return isinstance(d, dict) and isinstance(d.get("mean"), int | float)


def numbers(res: dict) -> dict[str, dict]:
    """{dotted name: summary} of every summary under TABLES in `res` (absent keys: none)."""
    out: dict[str, dict] = {}

    def walk(prefix: str, d, depth: int) -> None:
        if depth == 0:
            if _is_summary(d):
                out[prefix] = d
            return
        if isinstance(d, dict):
            for k in sorted(d):
                walk(f"{prefix}.{k}", d[k], depth - 1)

    for key, depth in TABLES:
        walk(key, res.get(key), depth)
    return out


def interval(d: dict) -> tuple[float, float] | None:
    """The 95 % interval of a summary: its ci95, else the t interval over its runs (None for
    fewer than two runs)."""
    ci = d.get("ci95")
    if isinstance(ci, list) and len(ci) == 2:
        return float(ci[0]), float(ci[1])
    runs = d.get("runs")
    if isinstance(runs, list) and len(runs) >= 2:
        return t_interval(runs)
    return None


def verdict(a: dict | None, b: dict | None) -> str:
    """How summary b (the second file's) stands to a (the first's); None: the file lacks it."""
    if a is None or b is None:
        return ONLY_B if a is None else ONLY_A
    ma, mb = float(a["mean"]), float(b["mean"])
    if abs(ma - mb) <= 1e-9 * max(1.0, abs(ma), abs(mb)):
        return SAME
    ia, ib = interval(a), interval(b)
    if ia is None or ib is None:
        return NO_INTERVAL
    return OVERLAPS if ia[0] <= ib[1] and ib[0] <= ia[1] else DIFFERS


def compare(a: dict, b: dict) -> list[tuple[str, dict | None, dict | None, str]]:
    """(name, summary in a, summary in b, verdict) of every number either file holds, by name."""
    na, nb = numbers(a), numbers(b)
    return [(k, na.get(k), nb.get(k), verdict(na.get(k), nb.get(k))) for k in sorted(na | nb)]


def _show(d: dict | None) -> str:
    if d is None:
        return "-"
    ci = interval(d)
    return f"{d['mean']:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")


def report(rows) -> list[str]:
    """One line per compared number (name, A, B, verdict), then a summary line."""
    w = max((len(r[0]) for r in rows), default=0)
    lines = [f"{name:<{w}}  A {_show(a)}  B {_show(b)}  {v}" for name, a, b, v in rows]
    count = {v: sum(r[3] == v for r in rows) for v in (DIFFERS, OVERLAPS, SAME, NO_INTERVAL)}
    one_side = sum(r[3] in (ONLY_A, ONLY_B) for r in rows)
    lines.append(
        f"{len(rows)} numbers: {count[DIFFERS]} differ beyond their 95 % intervals, "
        f"{count[OVERLAPS]} differ within them, {count[SAME]} same, {count[NO_INTERVAL]} differ "
        f"without an interval (not judged), {one_side} in one file only"
    )
    return lines


def load(path: str | Path) -> dict:
    """The results.json at `path` (CompareError when missing, unreadable or no JSON object)."""
    try:
        res = json.loads(Path(path).read_text())
    except OSError as exc:
        raise CompareError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CompareError(f"{path} is not JSON ({exc})") from None
    if not isinstance(res, dict):
        raise CompareError(f"{path} holds no JSON object (a results.json of `symjax reproduce`)")
    return res


def main(path_a: str | Path, path_b: str | Path) -> tuple[list[str], int]:
    """(lines to print, exit status): 0 when no number differs beyond its intervals, 1 when
    some do. CompareError for files that cannot be compared."""
    a, b = load(path_a), load(path_b)
    pa, pb = a.get("preset"), b.get("preset")
    if pa is None or pb is None:
        raise CompareError(f"{path_a if pa is None else path_b} names no preset: no results.json")
    if pa != pb:
        raise CompareError(f"{path_a} is of preset {pa}, {path_b} of {pb}: compare one preset's")
    rows = compare(a, b)
    if not rows:
        raise CompareError(f"neither {path_a} nor {path_b} holds a summary to compare")
    bad = [r for r in rows if r[3] == DIFFERS]
    return report(rows), 1 if bad else 0
