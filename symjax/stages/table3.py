"""Table III and the visual-vs-effect figure: novel objects categorised from three demonstrations by
effect matching (ours) or by the object encoder on their depth image (visual), then Task 1 / Task 2
with the assigned symbol, the same library and the same CNMP (no retraining).

Stage `fewshot` of `symjax reproduce`.
Paper (ours, Task 1 cm / Task 2 %): wide_block 4.83 / 44.3, torus 4.45 / 56.3, u_block 4.76 / 45.0,
t_block 5.87 / 31.3, cylinder 5.02 / 43.0; effect matching assigns torus -> cube and
t_block -> block_x, the encoder torus -> ball and t_block -> block_y.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from symjax.act.records import with_method
from symjax.act.run_tasks import run_stage
from symjax.config import Config
from symjax.fewshot import categorise
from symjax.io import write_json, write_jsonl
from symjax.sim.objects import resolve_object
from symjax.stages import paper
from symjax.stages.results import TaskTable
from symjax.stages.stats import mcnemar_pvalue, paired_t_pvalue

TESTS = "fewshot_tests.jsonl"  # every test's record (act.records)


def main(
    cfg: Config,
    agent,
    out: str | Path,
    backend: str = "auto",
    objects=None,
    progress: bool = False,
    batching: str = "stage",
) -> dict:
    """Categorise every novel object and run both tasks with each symbol -> fewshot_results.json
    (`progress`: a bar over the tests; `batching`: run_tasks.run_specs', "stage": every test of
    every object and symbol steps together)."""
    out = Path(out)
    objects = list(objects or cfg.plan.novel_objects)
    names = [resolve_object(o).name for o in objects]  # unknown objects fail before any work
    fewshot = {name: categorise(cfg, agent, obj, cfg.plan.fewshot_demos, backend=backend)
               for obj, name in zip(objects, names, strict=True)}  # fmt: skip
    # the same symbol on the same seeded tests plans and executes identically: run it once
    symbols = {}  # (object, symbol) -> its index in agents
    agents, which = [], {}  # which: (name, method) -> the index of its run
    for obj, name in zip(objects, names, strict=True):
        cat = fewshot[name]
        for method, z_o in (("ours", cat["effect_symbol"]), ("visual", cat["visual_symbol"])):
            if (obj, z_o) not in symbols:
                symbols[(obj, z_o)] = len(agents)
                agents.append((obj, z_o, agent.library, agent.controller))
            which[(name, method)] = symbols[(obj, z_o)]
    runs = run_stage(cfg, agents, backend, progress=progress, batching=batching)
    pvals, results, records = {"task1": {}, "task2": {}}, TaskTable(), []
    for name in names:
        ours, visual = (runs[which[(name, m)]] for m in ("ours", "visual"))
        for method, r in (("ours", ours), ("visual", visual)):
            results.add(name, method, r)
            records += with_method(r["records"], method)
        pvals["task1"][name] = paired_t_pvalue(
            ours["task1_errors_cm"].ravel(), visual["task1_errors_cm"].ravel()
        )
        pvals["task2"][name] = mcnemar_pvalue(
            ours["task2_success"].ravel(), visual["task2_success"].ravel()
        )
    tables = results.to_json()
    figure = _figure(tables["task1_error_cm"], tables["task2_success_pct"], out / "figures")
    res = {
        "schema_version": 1,
        "preset": cfg.preset,
        "fewshot": fewshot,
        **tables,
        "visual_vs_effect_pvalues": pvals,
        "paper": {**paper.by_object(paper.FEWSHOT_OBJECTS), "fewshot": paper.FEWSHOT},
        "tests_per_object": cfg.plan.tests_per_object,
        "runs": cfg.plan.runs,
        "figures": [figure] if figure else [],
    }
    out.mkdir(parents=True, exist_ok=True)
    write_jsonl(out / TESTS, records)
    write_json(out / "fewshot_results.json", res)
    return res


def _figure(t1: dict, t2: dict, out: Path) -> str | None:
    """Effect matching vs visual encoding per novel object: Task 1 error and Task 2 success, error
    bars the 95 % intervals over the tests (Student t, Wilson)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objs = list(t1)
    if not objs:
        return None
    x = np.arange(len(objs))
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, table, label in (
        (axes[0], t1, "Task 1 error (cm)"),
        (axes[1], t2, "Task 2 success (%)"),
    ):
        for k, (m, lab) in enumerate((("ours", "effect matching"), ("visual", "visual encoder"))):
            mean = np.array([table[o][m]["mean"] for o in objs])
            ci = np.array(
                [table[o][m].get("ci95", (v, v)) for o, v in zip(objs, mean, strict=True)]
            ).T
            ax.bar(x + 0.4 * k, mean, 0.4, yerr=np.abs(ci - mean), capsize=2, label=lab)
        ax.set_xticks(x + 0.2, objs, rotation=20)
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)  # an all-zero panel still reads as 0, not as -0.04..0.04
    axes[1].set_ylim(0, 100)
    fig.legend(*axes[0].get_legend_handles_labels(), ncol=2, loc="lower center",
               bbox_to_anchor=(0.5, 1.0), frameon=False)  # fmt: skip
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "visual_vs_effect.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return "visual_vs_effect.png"
