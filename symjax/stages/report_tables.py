"""Markdown rows of report.md's tables: a value with its 95 % interval, one row per method."""

from __future__ import annotations

from symjax.stages import paper

# (method, label) in the order Tables II and III list them under each object
METHODS = (
    ("ours", "ours"),
    ("visual", "ours, visual symbol"),
    ("ik", "ours, IK execution (ceiling)"),
    ("oracle", "recorded-mean oracle (ceiling)"),
    ("simulator", "simulator planner (ceiling of the primitives)"),
    ("diffusion_policy", "Diffusion Policy (image)"),
    ("dp_lowdim", "Diffusion Policy (low-dim)"),
    ("do_nothing", "do nothing"),
)
PAPER_METHOD = {"ours": "ours", "diffusion_policy": "diffusion_policy"}
KEYS = ("task1_error_cm", "task2_success_pct")


def p_value(x) -> str:
    return "—" if x is None else f"{x:.3g}"


def mean(d: dict | None, digits: int = 2) -> str:
    return "—" if not d else f"{d['mean']:.{digits}f}"


def cell(d: dict | None, digits: int = 2, n: int | None = None) -> str:
    """`mean [lo, hi]` (95 % interval over the tests), the spread over runs where there are
    several, and n where it is not the table's `n`; a single run without per-test values shows
    its mean alone: a std of one value would read as no spread."""
    if not d:
        return "—"
    s = f"{d['mean']:.{digits}f}"
    if "ci95" in d:
        lo, hi = d["ci95"]
        s += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    runs = len(d.get("runs", []))
    if runs > 1:
        s += f", sd {d['std']:.{digits}f} over {runs} runs"
    elif "ci95" not in d:
        s += " (1 run)"
    if "n" in d and d["n"] != n:
        s += f" (n={d['n']})"
    return s


def seed_cell(d: dict | None, digits: int = 2) -> str:
    """Table I: `mean ± std [lo, hi] (k seeds)`, or `mean (1 seed)` (no spread to show)."""
    if not d:
        return "—"
    k = len(d.get("runs", []))
    if k < 2:
        return f"{d['mean']:.{digits}f} (1 seed)"
    s = f"{d['mean']:.{digits}f} ± {d['std']:.{digits}f}"
    if "ci95" in d:
        s += f" [{d['ci95'][0]:.{digits}f}, {d['ci95'][1]:.{digits}f}]"
    return s + f" ({k} seeds)"


def seed_table(per_seed: dict) -> list[str]:
    """One row per variant and seed: error, the layout floor (where recorded), symbols in use,
    whether stage 1 collapsed."""
    if not per_seed:
        return []
    floor = any("layout_floor_cm" in d for seeds in per_seed.values() for d in seeds)
    L = [
        "",
        "| variant | seed | error (cm) |"
        + (
            " layout floor (cm) | floor, 8 direction cells (cm) | direction R | start R² |"
            if floor
            else ""
        )
        + " object symbols | action codes per primitive (push / pick-X / pick-Y) | "
        "stage 1 collapsed |",
        "| --- | ---: | ---: |"
        + (" ---: | ---: | --- | --- |" if floor else "")
        + " ---: | --- | --- |",
    ]
    for v, seeds in per_seed.items():
        for d in seeds:
            codes = _by_primitive(d["action_codes_per_primitive"], str)
            f = d.get("layout_floor_cm")
            cell = (f" {_num(f)} | {_num(d.get('direction_floor_cm'))} | "
                    f"{_resultants(d.get('direction_resultant'))} | "
                    f"{_resultants(d.get('start_r2'))} |") if floor else ""  # fmt: skip
            L.append(
                f"| {v} | {d['seed']} | {d['effect_error_cm']:.2f} |{cell} "
                f"{d['distinct_object_symbols']} | {codes} | "
                f"{'yes' if d['stage1']['collapsed'] else 'no'} |"
            )
    shared = [(v, d["seed"], g) for v, seeds in per_seed.items() for d in seeds
              for g in d.get("shared_object_symbols", [])]  # fmt: skip
    if shared:
        L += ["", "Objects sharing an object symbol, and how far their recorded position effects "
              "lie apart under the same primitive and direction (cm, mean over cells) against "
              "the gap sampling noise alone leaves:", ""]  # fmt: skip
        L += [f"- {v} seed {seed}: {' and '.join(g['objects'])} (z_o={g['z_o']}): "
              f"{g['gap_cm']:.2f} vs {g['noise_cm']:.2f} over {g['cells']} cells"
              for v, seed, g in shared]  # fmt: skip
    if floor:
        L += [
            "",
            "*Layout floor*: the error of predicting each test row by the mean recorded effect of "
            "the training rows that share its (z_o, z_a): the best a decoder that sees only the "
            "symbols can do with this seed's symbols (docs/experiments.md). *8 direction "
            "cells*: the same with the seed's object symbols and, in place of its action codes, "
            "primitive × 8 direction sectors: what action codes that split each primitive by "
            "direction alone would reach. *Direction R*: per primitive (push / pick-X / pick-Y), "
            "the mean resultant length of the push or place directions within each action code "
            "(training rows): 1 when a code holds one direction, 0.97 for 8 equal sectors. *Start "
            "R²*: per primitive, the share of the variance of the object's start position that "
            "the action codes explain: the effects are relative to the start, so codes that split "
            "on it spend symbols on nothing they can predict.",
        ]
    return L


def _num(f) -> str:
    return "—" if f is None else f"{f:.2f}"


def _resultants(r: dict | None) -> str:
    return "—" if not r else _by_primitive(r, lambda v: f"{v:.2f}")


# the columns' order (push / pick-X / pick-Y): results.json holds them sorted by name
COLUMN_PRIMITIVES = ("push", "pick_place_x", "pick_place_y")


def _by_primitive(d: dict, fmt) -> str:
    """A per-primitive dict's values in the column order, "—" for a primitive it lacks."""
    return " / ".join(fmt(d[k]) if k in d else "—" for k in COLUMN_PRIMITIVES)


def rows_of(res: dict, obj: str) -> dict:
    """{method: {"task1_error_cm": summary, "task2_success_pct": summary}} of one object: the
    run's methods, the oracle rows and do nothing (summaries a stage did not compute are absent)."""
    out: dict = {}
    for key in KEYS:
        found = dict(res.get(key, {}).get(obj, {}))
        found |= res.get("oracle_ceiling_stats", {}).get(key, {}).get(obj, {})
        if obj in res.get("do_nothing", {}).get(key, {}):
            found["do_nothing"] = res["do_nothing"][key][obj]
        for m, d in found.items():
            out.setdefault(m, {})[key] = d
    return out


def empty_note(d1: dict | None, d2: dict | None) -> str:
    """ "planned nothing in k/n tests" of a row (per task where the two differ)."""
    got = [(t, d) for t, d in (("Task 1", d1), ("Task 2", d2)) if d and d.get("empty_plans")]
    if not got:
        return ""
    parts = [(t, d["empty_plans"], d.get("n", "?")) for t, d in got]
    if len(parts) == 2 and parts[0][1:] == parts[1][1:]:
        return f"planned nothing in {parts[0][1]}/{parts[0][2]} tests of each task"
    return "planned nothing in " + ", ".join(f"{k}/{n} {t} tests" for t, k, n in parts)


BASELINES = ("diffusion_policy", "dp_lowdim")  # compared with ours only where they act at all


def beats_doing_nothing(row: dict | None, nothing: dict | None, key: str) -> bool | None:
    """Whether a method's summary beats the do-nothing row on one task (Task 1: a smaller mean
    error; Task 2: a higher success rate); None where either is missing."""
    if not row or not nothing:
        return None
    if key == "task1_error_cm":
        return row["mean"] < nothing["mean"]
    return row["mean"] > nothing["mean"]


def common_n(res: dict, objs: list[str]) -> int | None:
    """The number of tests behind most cells of the table (printed once, above it)."""
    ns = [d["n"] for o in objs for ms in rows_of(res, o).values() for d in ms.values() if "n" in d]
    return max(set(ns), key=ns.count) if ns else None


def planning_table(title: str, res: dict, objs: list[str]) -> list[str]:
    """Table II or III: under each object one row per method with Task 1 error (cm) and Task 2
    success (%), each with its 95 % interval, the paper's value and p against ours."""
    pv = res.get("task_pvalues", {})
    vv = res.get("visual_vs_effect_pvalues", {})
    n = common_n(res, objs)
    L = [f"## {title}", ""]
    if n:
        L += [
            f"Mean over n = {n} tests (runs × tests per object), its 95 % interval in brackets: "
            "Student t for the error, Wilson score for the success rate. *p*: the row against "
            "ours on the same tests (paired t, McNemar). *do nothing*: every test scored with the "
            "object left at its start. A baseline that does no better than doing nothing on a "
            "task gets no p (*n/c*): beating it says nothing about ours.",
            "",
        ]
    L += [
        "| object | method | Task 1 error (cm) | paper | p | Task 2 success (%) | paper | p | "
        "note |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for o in objs:
        rows = rows_of(res, o)
        first = True
        for m, label in METHODS:
            if m not in rows:
                continue
            d1, d2 = rows[m].get("task1_error_cm"), rows[m].get("task2_success_pct")
            paper1 = paper.TASK1_CM.get(PAPER_METHOD.get(m), {}).get(o)
            paper2 = paper.TASK2_PCT.get(PAPER_METHOD.get(m), {}).get(o)
            pvals = {"diffusion_policy": pv, "visual": vv}.get(m, {})
            if m == "dp_lowdim":  # the low-dim policy's p against ours (report.py)
                pvals = res.get("dp_lowdim_pvalues", {})
            p = {}
            for key, task in zip(KEYS, ("task1", "task2"), strict=True):
                p[task] = p_value(pvals.get(task, {}).get(o)) if pvals else ""
                nothing = rows.get("do_nothing", {}).get(key)
                if m in BASELINES and beats_doing_nothing(rows[m].get(key), nothing, key) is False:
                    p[task] = "n/c"
            L.append(
                f"| {o if first else ''} | {label} | {cell(d1, 2, n)} | "
                f"{'—' if paper1 is None else f'{paper1:.2f}'} | {p['task1']} | "
                f"{cell(d2, 1, n)} | {'—' if paper2 is None else f'{paper2:.1f}'} | "
                f"{p['task2']} | {empty_note(d1, d2)} |"
            )
            first = False
    L.append("")
    return L


def fewshot_table(res: dict, novel: list[str]) -> list[str]:
    """Each novel object's effect and visual symbols, nearest seen objects and both results."""
    L = [
        "## Few-shot categorisation and visual-vs-effect",
        "",
        "| object | effect symbol (nearest seen) | visual symbol (nearest seen) "
        "| paper effect / visual | Task 1 effect / visual (cm), p "
        "| Task 2 effect / visual (%), p |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    pv = res.get("visual_vs_effect_pvalues", {})
    for o in novel:
        f = res["fewshot"][o]
        pp = paper.FEWSHOT.get(o)
        paper_s = f"{pp['nearest_seen_by_effect']} / {pp['nearest_seen_by_visual']}" if pp else "—"
        a1 = res["task1_error_cm"].get(o, {})
        a2 = res.get("task2_success_pct", {}).get(o, {})
        nothing = a1.get("visual", {}).get("empty_plans")
        mark = " (planned nothing)" if nothing and nothing == a1["visual"].get("n") else ""
        L.append(
            f"| {o} | {_symbol(f, 'effect')} | {_symbol(f, 'visual')} | {paper_s} | "
            f"{mean(a1.get('ours'))} / {mean(a1.get('visual'))}{mark}, "
            f"p={p_value(pv.get('task1', {}).get(o))} | "
            f"{mean(a2.get('ours'), 0)} / {mean(a2.get('visual'), 0)}, "
            f"p={p_value(pv.get('task2', {}).get(o))} |"
        )
    L.append("")
    return L


def _symbol(f: dict, kind: str) -> str:
    """'z (nearest seen)', or, for a symbol no seen object carries, says so."""
    z, near = f[f"{kind}_symbol"], f[f"nearest_seen_by_{kind}"]
    if f.get(f"{kind}_symbol_carriers") == []:
        return f"{z} (no seen object's; closest: {near})"
    return f"{z} ({near})"
