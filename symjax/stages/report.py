"""results.json (docs/architecture.md) and report.md assembled from the stage outputs of one
`symjax reproduce` directory; every number in the report is read from those files, none typed."""

from __future__ import annotations

import shutil
from pathlib import Path

import jax
import numpy as np

from symjax.config import Config
from symjax.io import read_json, read_jsonl, write_json
from symjax.sim.objects import ObjectError, resolve_object
from symjax.stages import ORDER, do_nothing, outputs, paper
from symjax.stages.figures import learning_curves, planning_chart
from symjax.stages.outcomes import outcome_table, task2_outcomes
from symjax.stages.report_tables import (
    METHODS,
    fewshot_table,
    p_value,
    planning_table,
    seed_cell,
    seed_table,
)
from symjax.stages.results import TABLE_KEYS, TaskTable
from symjax.stages.schema import BitAblation, CnmpResults, TableOne
from symjax.stages.stats import mcnemar_pvalue, paired_t_pvalue

# every stage's per-test records (act.records), under the run directory
# every method's per-test records: the stages' JSON-lines outputs
RECORDS = tuple(f for fs in outputs.OUTPUTS.values() for f in fs if f.endswith(".jsonl"))
CHART = "planning_tables.png"  # Tables II and III as bars, in out/figures/
CURVES = "learning_curves.png"


def _task_pvalues(per_test: dict, other: str = "diffusion_policy") -> dict:
    """Ours vs `other` (the image Diffusion Policy unless named) on matched tests: paired t
    (Task 1), McNemar (Task 2)."""
    out = {"task1": {}, "task2": {}}
    for task, test in (("task1", paired_t_pvalue), ("task2", mcnemar_pvalue)):
        for obj, m in per_test[task].items():
            if "ours" in m and other in m:
                a, b = np.ravel(m["ours"]), np.ravel(m[other])
                if a.shape == b.shape:
                    out[task][obj] = test(a, b)
    return {k: v for k, v in out.items() if v}


def _do_nothing(cfg: Config, objects: list[str]) -> dict:
    """The do-nothing summaries of the objects that resolve to a scene (an object given as an
    MJCF path is known here only by its name, so it has no do-nothing row)."""
    known = []
    for o in objects:
        try:
            resolve_object(o)
            known.append(o)
        except ObjectError:
            pass
    res = do_nothing.main(cfg, known) if known else {}
    return {k: res[k] for k in ("task1_error_cm", "task2_success_pct")} if res else {}


def _device() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '')}".rstrip(":")


def _typed(schema, d: dict | None):
    """A stage's results file as its schema (None: the stage did not run)."""
    return None if d is None else schema.from_dict(d)


def assemble(cfg: Config, out: Path, device: str | None = None) -> dict:
    """Write out/results.json, out/report.md and out/figures/; return the results. device: where
    the stages ran, when not all on this process's JAX device (runs assembled from several
    machines)."""
    out = Path(out)
    stages = read_json(out / "stages.json") or {}
    outputs.verify(out, stages)  # before any stage output is read
    train = _typed(TableOne, read_json(out / "train" / "results.json"))
    cnmp = _typed(CnmpResults, read_json(out / "plan" / "cnmp_results.json"))
    tasks = read_json(out / "plan" / "results.json")
    fewshot = read_json(out / "plan" / "fewshot_results.json")
    dp = read_json(out / "baseline" / "results.json")
    ablation = _typed(BitAblation, read_json(out / "ablation" / "results.json"))
    oracle = read_json(out / "plan" / "oracle_results.json")

    res: dict = {
        "schema_version": 1,
        "preset": cfg.preset,
        "backend": cfg.collect.backend,
        "device": device or _device(),
    }
    if train is not None:
        res |= train.section()
    merged = TaskTable.merged([tasks, fewshot, dp])
    table = merged.annotated()
    t1, t2 = table["task1_error_cm"], table["task2_success_pct"]
    if t1:
        res["task1_error_cm"] = t1
    if t2:
        res["task2_success_pct"] = t2
    pv = _task_pvalues(merged.per_test)
    if pv:
        res["task_pvalues"] = pv
    pv_lowdim = _task_pvalues(merged.per_test, "dp_lowdim")  # the low-dim Diffusion Policy
    if pv_lowdim:
        res["dp_lowdim_pvalues"] = pv_lowdim
    if oracle:
        ceiling = TaskTable.from_json(oracle).annotated()
        res["oracle_ceiling"] = {
            key: {o: {m: d["mean"] for m, d in ms.items()} for o, ms in ceiling[key].items()}
            for key in TABLE_KEYS
        }
        res["oracle_ceiling_stats"] = ceiling
    objects = list(dict.fromkeys([*t1, *t2]))
    if objects:
        res["do_nothing"] = _do_nothing(cfg, objects)
    if ablation is not None:
        res["bit_ablation"] = ablation.section()
    if fewshot:
        keys = (
            "effect_symbol",
            "visual_symbol",
            "nearest_seen_by_effect",
            "nearest_seen_by_visual",
        )
        carriers = ("effect_symbol_carriers", "visual_symbol_carriers")  # recorded since added
        carriers += ("match_rule", "match_margin", "match_ambiguous")  # likewise
        res["fewshot"] = {
            o: {k: f[k] for k in (*keys, *carriers) if k in f}
            for o, f in fewshot["fewshot"].items()
        }
        res["visual_vs_effect_pvalues"] = fewshot["visual_vs_effect_pvalues"]
    if cnmp is not None:
        res["cnmp"] = cnmp.section()
    if tasks:
        res["planner"] = {
            k: tasks["planner"][k] for k in ("median_ms", "p95_ms", "expansions_median")
        }
    timing = {n: stages[n]["seconds"] for n in ORDER if stages.get(n, {}).get("done")}
    if "tasks" in stages:
        timing["plan"] = stages["tasks"]["plan_s"]
        timing["execute"] = stages["tasks"]["tasks_s"] - stages["tasks"]["plan_s"]
    if timing:
        timing["total"] = sum(s["seconds"] for s in stages.values() if s.get("done"))
        res["timing_s"] = timing
    records = [r for f in RECORDS if (out / f).exists() for r in read_jsonl(out / f)]
    outcomes = task2_outcomes(records)
    if outcomes:
        res["task2_outcomes"] = outcomes
    figures = copy_figures(out)
    res["figures"] = figures + _report_figures(res, out, objects)
    res["videos"] = (stages.get("videos") or {}).get("videos", [])
    write_json(out / "results.json", res)
    (out / "report.md").write_text(render_report(res, train, cnmp, fewshot))
    return res


def copy_figures(out: Path) -> list[str]:
    """Every stage's PNGs into out/figures/ (prefixed by the stage when two share a name)."""
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    names = []
    for sub in ("train", "plan", "baseline", "ablation"):
        for png in sorted((out / sub).rglob("*.png")):
            name = png.name if png.name not in names else f"{sub}_{png.name}"
            shutil.copyfile(png, figs / name)
            names.append(name)
    return names


def _report_figures(res: dict, out: Path, objects: list[str]) -> list[str]:
    """The report's own figures in out/figures/: the Tables II/III chart, the learning curves."""
    try:
        made = [
            planning_chart(res, objects, out / "figures" / CHART),
            learning_curves(out, out / "figures" / CURVES),
        ]
    except ImportError as exc:  # matplotlib missing (e.g. a bare GPU box): numbers still count
        print(f"report figures skipped: {exc}")
        return []
    return [p.name for p in made if p is not None]


FIGURE_NOTES = {
    CHART: "Tables II and III as bars: every method, do nothing and the paper per object; error "
    "bars are the 95 % intervals over the tests (Student t for Task 1, Wilson for Task 2).",
    CURVES: "Learning curves of every trained model of the run (effect networks per variant, seed "
    "and action-bit setting, the CNMPs, the Diffusion Policy): train solid, validation dashed.",
}


def render_report(
    res: dict, train: TableOne | None, cnmp: CnmpResults | None, fewshot: dict | None
) -> str:
    """The paper's tables with the paper's numbers beside ours (markdown), from res; train gives
    Table I's symbol statistics (cnmp is not read: res holds its numbers)."""
    L = [
        f"# symjax reproduction — preset `{res['preset']}`",
        "",
        f"Backend `{res['backend']}`, device `{res['device']}`. Every number below is read from "
        "`results.json` and the stage outputs beside it.",
        "",
    ]
    if "effect_error_cm" in res:
        L += ["## Table I — position-effect prediction error (cm)", ""]
        L += [
            "L1 norm over xyz, mean over samples and time (the paper's equation); the per-element "
            "mean absolute error is a third of it. Ours: mean ± std over seeds with a 95 % "
            "Student-t interval over them; one seed has no spread to show.",
            "",
            "| variant | paper | ours | p (paired t, vs ours) | ours, per-element MAE |",
            "| --- | ---: | ---: | ---: | ---: |",
        ]
        for v, (m, s) in paper.EFFECT_ERROR_CM.items():
            ours = res["effect_error_cm"].get(v)
            p = res["effect_error_pvalues"].get(v)
            mae = res.get("effect_mae_cm", {}).get(v)
            L.append(f"| {v} | {m:.2f} ± {s:.3f} | {seed_cell(ours)} | {p_value(p)} | "
                     f"{seed_cell(mae)} |")  # fmt: skip
        L += seed_table(res.get("per_seed", {}))
        sym = train.symbols.get("ours") if train is not None else None
        if sym:
            L += [
                "",
                f"Symbols of `ours` (seed 0): {sym['distinct_z_o']} object symbols and "
                f"{sym['distinct_z_a']} action symbols in use; push vs pick-and-place confusion "
                f"{100 * sym['push_vs_pick_confusion']:.1f} %. Object × z_o:",
                "",
            ]
            for obj, row in sym["object_x_z_o"].items():
                L.append(f"- {obj}: " + ", ".join(f"z_o={z}: {n}" for z, n in enumerate(row) if n))
        L.append("")
    if "cnmp" in res:
        c = res["cnmp"]
        L += [
            "## CNMP controller",
            "",
            f"Held-out joint-trajectory error {c['trajectory_error_rad']:.4f} rad; executing the "
            f"generated trajectories leaves the object {c['physical_effect_error_cm']:.2f} cm "
            "(L1, mean over time) from the recorded effect.",
            "",
        ]
    seen = [o for o in res.get("task1_error_cm", {}) if o in paper.SEEN or o == "ball"]
    if seen:
        L += planning_table("Table II — planning on seen objects", res, seen)
        if "oracle_ceiling_stats" in res:
            L += [
                "The ceiling rows use the same tests, planner and success rule. *IK execution*: "
                "the agent's library, each action symbol executed by exact inverse kinematics as "
                "the exploration primitive it stands for (what the CNMP costs). *Recorded-mean "
                "oracle*: a library of the recorded interactions' mean effects per primitive, "
                "direction sector and lift band, executed by exact IK (what planning over "
                "averaged effects reaches). *Simulator planner*: no learning; each step the "
                "candidate primitives (direction, lift, partial time) are simulated from the "
                "test's state and the best by the task's score is executed, on the first tests "
                "of each set (its n): what the primitives allow at all.",
                "",
            ]
    novel = [o for o in res.get("task1_error_cm", {}) if o in (fewshot or {}).get("fewshot", {})]
    if novel:
        L += planning_table("Table III — planning on novel objects (few-shot)", res, novel)
    if CHART in res.get("figures", []):
        L += [f"Both tables as a chart: [{CHART}](figures/{CHART}).", ""]
    if novel:
        L += fewshot_table(res, novel)
    if "task2_outcomes" in res:
        L += outcome_table(res["task2_outcomes"], dict(METHODS))
    if "bit_ablation" in res:
        ab = res["bit_ablation"]
        objs = list(next(iter(ab.values()))["task1_error_cm"])
        L += ["## Action-bit ablation (Task 1 error, cm)", ""]
        L += ["| s_a | " + " | ".join(objs) + " | median plan time (ms) |"]
        L += ["| --- |" + " ---: |" * (len(objs) + 1)]
        for s in sorted(ab, key=int):
            row = " | ".join(f"{ab[s]['task1_error_cm'][o]:.2f}" for o in objs)
            L.append(f"| {s} | {row} | {ab[s]['plan_time_ms']:.1f} |")
        L.append("")
    if "planner" in res:
        p = res["planner"]
        L += [
            "## Planner",
            "",
            f"A* over the library: median {p['median_ms']:.1f} ms, p95 {p['p95_ms']:.1f} ms, "
            f"median {p['expansions_median']:.0f} expansions per plan.",
            "",
        ]
    if "timing_s" in res:
        L += ["## Timing (s)", "", "| stage | seconds |", "| --- | ---: |"]
        L += [f"| {k} | {v:.0f} |" for k, v in res["timing_s"].items()]
        L.append("")
    if res.get("figures") or res.get("videos"):
        L += ["## Figures and videos", ""]
        for f in res.get("figures", []):
            L += [f"![{f}](figures/{f})", *([FIGURE_NOTES[f]] if f in FIGURE_NOTES else []), ""]
        L += [f"- [{v}]({v})" for v in res.get("videos", [])]
        L.append("")
    return "\n".join(L)
