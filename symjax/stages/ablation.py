"""The action-bit ablation: s_a in {4, 5, 6}, Task 1 error per object and planning time (figure).

Stage `ablation` of `symjax reproduce` (writes ablation/ under the run).
Each s_a trains its own `ours` network (first seed), library and CNMP, then runs Task 1 (every
object's tests stepping together).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from symjax.act.agent import build_agent
from symjax.act.run_tasks import object_symbol, run_stage
from symjax.config import Config
from symjax.io import write_json
from symjax.stages.schema import AblationRow, BitAblation
from symjax.train.loop import train_variant

BITS = (4, 5, 6)


def main(
    cfg: Config,
    ds,
    out: str | Path,
    backend: str = "auto",
    bits=BITS,
    progress: bool = True,
    reuse: dict | None = None,
) -> dict:
    """reuse: {s_a: Agent} already trained with this config except s_a (e.g. the main agent)."""
    out = Path(out)
    rows: dict[int, AblationRow] = {}
    for s_a in bits:
        c = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, s_a=s_a))
        c = dataclasses.replace(
            c,
            train=dataclasses.replace(
                c.train, stage1_action_bits=min(c.train.stage1_action_bits, s_a)
            ),
        )
        if reuse and s_a in reuse:
            agent = reuse[s_a]
        else:
            trained = train_variant(
                c,
                ds,
                "ours",
                out / f"s_a{s_a}" / "ours",
                seeds=c.train.seeds[:1],
                progress=progress,
            )
            agent = build_agent(c, ds, trained, out / f"s_a{s_a}" / "agent", progress=progress)
        objs = c.plan.task_objects
        agents = [(o, object_symbol(agent.trained, o, c), agent.library, agent.controller)
                  for o in objs]  # fmt: skip
        runs = run_stage(c, agents, backend, tasks=(1,))  # every object's tests together
        errors = {o: float(r["task1_errors_cm"].mean()) for o, r in zip(objs, runs, strict=True)}
        times = [t for r in runs for t in r["plan_ms"]]
        rows[s_a] = AblationRow(errors, float(np.median(times)))
    res = BitAblation(rows)
    figure = _figure(res, out)
    summary = dataclasses.replace(res, figures=[figure] if figure else []).to_dict()
    write_json(out / "results.json", summary)
    return summary


def _figure(res: BitAblation, out: Path) -> str | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    bits = sorted(res.rows)
    objects = list(res.rows[bits[0]].task1_error_cm)
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    w = 0.8 / len(bits)
    for i, s in enumerate(bits):
        a.bar(
            np.arange(len(objects)) + i * w,
            [res.rows[s].task1_error_cm[o] for o in objects],
            w,
            label=f"s_a={s}",
        )
    a.set_xticks(np.arange(len(objects)) + w * (len(bits) - 1) / 2, objects)
    a.set_ylabel("Task 1 error (cm)"), a.set_ylim(bottom=0)
    # above the bars, so that it covers none
    a.legend(ncol=len(bits), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    b.plot(bits, [res.rows[s].plan_time_ms for s in bits], "o-")
    b.set_xticks(bits)  # whole bits only
    b.set_xlabel("action bits s_a"), b.set_ylabel("median planning time (ms)")
    b.set_ylim(bottom=0)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "bit_ablation.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return "bit_ablation.png"
