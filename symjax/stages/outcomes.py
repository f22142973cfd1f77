"""Where Task 2's objects end, per method and object: the ruler of why stacking fails.

Read from the stages' per-test records (act.records): each Task 2 test is put in one class by its
final position against the target block (footprint TARGET_HALF, height target_height) and the
object's resting height, which the record's goal gives (goal z = target_height + rest_z + the
middle of DROP_RANGE). With it, per method and object, how far (horizontally) the last executed
step's measured position lies from the one its plan predicted (the step that should have put the
object over the target).
"""

from __future__ import annotations

import numpy as np

from symjax.act.tasks import DROP_RANGE, TARGET_HALF

ON_LEVEL = 0.015  # m: the success rule's height tolerance (tasks.stacked)
BESIDE = 0.05  # m beyond the target's footprint that counts as beside it
OUTCOMES = (
    "stacked",
    "over the target, off its top",  # held, tipped on it, or perched on its edge
    "beside the target",  # on the table within BESIDE of the footprint
    "on the table, away",
    "off the table",
    "elsewhere",  # leaning on the target, tipped beside it, still lifted away from it
    "nothing executed",
)


def outcome(rec: dict) -> str:
    """The class (OUTCOMES) of one Task 2 record."""
    if rec["stacked"]:
        return "stacked"
    if not rec["steps"] and rec["plans"]:  # a policy that does not plan records no steps
        return "nothing executed"
    final, txy, h = np.asarray(rec["final"]), np.asarray(rec["target_xy"]), rec["target_height"]
    rest_z = rec["goal"][2] - h - (DROP_RANGE[0] + DROP_RANGE[1]) / 2
    off = np.abs(final[:2] - txy)
    if final[2] < 0:
        return "off the table"
    if np.all(off < TARGET_HALF):
        return "over the target, off its top"
    if abs(final[2] - rest_z) < ON_LEVEL:
        return "beside the target" if np.all(off < TARGET_HALF + BESIDE) else "on the table, away"
    return "elsewhere"


def _last_miss_cm(rec: dict) -> float | None:
    """Horizontal distance (cm) between the last executed step's predicted and measured
    positions (horizontal: a plan ends holding the object above the target, and the drop that
    follows is not a miss)."""
    if not rec["steps"]:
        return None
    last = rec["steps"][-1]
    return 100 * float(np.linalg.norm(np.subtract(last["reached"][:2], last["predicted"][:2])))


def task2_outcomes(records: list[dict]) -> dict:
    """{method: {object: {"n", "outcomes": {class: count}, "last_step_miss_cm": median or None}}}
    over the Task 2 records of every run."""
    out: dict = {}
    for r in records:
        if r["task"] != 2:
            continue
        d = out.setdefault(r["method"], {}).setdefault(r["object"], {"n": 0, "outcomes": {},
                                                                      "_miss": []})  # fmt: skip
        d["n"] += 1
        c = outcome(r)
        d["outcomes"][c] = d["outcomes"].get(c, 0) + 1
        miss = _last_miss_cm(r)
        if miss is not None:
            d["_miss"].append(miss)
    for objs in out.values():
        for d in objs.values():
            miss = d.pop("_miss")
            d["last_step_miss_cm"] = round(float(np.median(miss)), 2) if miss else None
            d["outcomes"] = {c: d["outcomes"][c] for c in OUTCOMES if c in d["outcomes"]}
    return out


def outcome_table(section: dict, methods: dict[str, str]) -> list[str]:
    """Markdown: one row per method and object (methods: {key: label}, in that order)."""
    L = [
        "## Task 2 — where the objects end",
        "",
        "Per method and object, the share of tests (%) ending in each way; *last-step miss*: the "
        "median horizontal distance between where the plan predicted its last executed step to "
        "leave the object and where the object ended (none for a policy that does not plan).",
        "",
        "| object | method | n | " + " | ".join(OUTCOMES) + " | last-step miss (cm) |",
        "| --- | --- | ---: |" + " ---: |" * (len(OUTCOMES) + 1),
    ]
    objects = list(dict.fromkeys(o for objs in section.values() for o in objs))
    for obj in objects:
        first = True
        for m, label in methods.items():
            d = section.get(m, {}).get(obj)
            if d is None:
                continue
            share = [f"{100 * d['outcomes'].get(c, 0) / d['n']:.0f}" for c in OUTCOMES]
            miss = d["last_step_miss_cm"]
            L.append(
                f"| {obj if first else ''} | {label} | {d['n']} | " + " | ".join(share) + " | "
                f"{'—' if miss is None else f'{miss:.1f}'} |"
            )
            first = False
    return L + [""]
