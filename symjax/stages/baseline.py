"""Table II / III, Diffusion Policy column: train (or resume) the DP baseline on the exploration
data, then run Task 1 (reposition) and Task 2 (stack) on the preset's task objects and any others
given, on the same seeded tests as `ours` (run r uses test seed r).

Stage `baseline` of `symjax reproduce`, or `symjax baseline dp`. Writes out/dp/ (checkpoint,
norm, metrics.jsonl), the learning curve out/dp_learning_curve.png and out/results.json with
task1_error_cm / task2_success_pct entries {"<object>": {"diffusion_policy": {...}}}, merged into
an existing results.json.
"""

from __future__ import annotations

import time
from pathlib import Path

from symjax.act.records import episode_records, with_method
from symjax.act.run_tasks import tests_progress
from symjax.baselines.dp_plot import plot_learning_curve, read_metrics
from symjax.baselines.dp_tasks import n_chunks, run_dp_task
from symjax.baselines.dp_train import param_counts, train_dp
from symjax.config import Config
from symjax.data.dataset import load_dataset
from symjax.fingerprint import check, fingerprint
from symjax.io import read_json, read_jsonl, write_json, write_jsonl
from symjax.sim.objects import resolve_object
from symjax.stages import paper
from symjax.stages.results import TaskTable

METHOD = "diffusion_policy"
TESTS = "tests.jsonl"  # every test's record (act.records): start, goal, final, score


def _old_records(out: Path) -> list[dict]:
    """The records of an earlier run into `out` (its other objects are kept)."""
    path = out / TESTS
    return read_jsonl(path) if path.exists() else []


def main(
    cfg: Config,
    data: str | Path,
    out: str | Path,
    objects: list[str] | None = None,
    backend: str = "auto",
    progress: bool = True,
) -> dict:
    """-> results dict (also written to out/results.json). objects: names or MJCF paths added to
    cfg.plan.task_objects."""
    out = Path(out)
    todo = list(dict.fromkeys(list(cfg.plan.task_objects) + list(objects or [])))
    names = {o: resolve_object(o).name for o in todo}  # unknown objects fail before training
    t0 = time.perf_counter()
    ds = load_dataset(data)
    check(out / "dp", fingerprint(cfg, ("dp",), ds.manifest))
    policy = train_dp(cfg, ds, out / "dp", progress)
    t_train = time.perf_counter() - t0
    curve = None
    try:
        png = out / "dp_learning_curve.png"  # beside results.json, which names it
        curve = plot_learning_curve(out / "dp" / "metrics.jsonl", png, f"preset {cfg.preset}").name
    except ImportError as exc:  # matplotlib missing (e.g. a bare GPU box): numbers still count
        print(f"learning curve skipped: {exc}")
    last = read_metrics(out / "dp" / "metrics.jsonl")[-1]
    c = cfg.dp
    training = {
        "epochs": c.epochs,
        "steps": last["step"],
        "final_train_loss": last["train_loss"],
        "final_val_loss_ema": last["val_loss_ema"],
        "parameters": param_counts(policy.params),
        "learning_curve": curve,
    }
    previous = read_json(out / "results.json", {})  # a run of other objects is kept
    table, detail, done = TaskTable.from_json(previous), {}, []
    records = [r for r in _old_records(out) if r["object"] not in names.values()]
    timing = {"train": t_train}
    res: dict = {}
    for obj in todo:
        t_obj = time.perf_counter()
        errs, succs = [], []
        n = cfg.plan.tests_per_object
        with tests_progress(progress, cfg.plan.runs * 2 * n, f"dp tests {names[obj]}"):
            for run in range(cfg.plan.runs):
                r1, r2 = (
                    run_dp_task(cfg, task, obj, policy, n, seed=run, backend=backend)
                    for task in (1, 2)
                )
                errs.append(r1["errors_cm"])
                succs.append(r2["success"])
                for r in (r1, r2):
                    records += with_method(episode_records(r, run), METHOD)
                if run == 0:
                    detail[names[obj]] = {
                        "task1_errors_cm": r1["errors_cm"].round(2).tolist(),
                        "task1_executions": r1["executions"].tolist(),
                        "task2_success": r2["success"].tolist(),
                        "task2_executions": r2["executions"].tolist(),
                    }
        # [runs][tests], for the intervals and the paired tests against ours
        table.add(names[obj], METHOD, {"task1_errors_cm": errs, "task2_success": succs})
        done.append(names[obj])
        timing[names[obj]] = time.perf_counter() - t_obj
        # written after every object: a run cut short keeps the objects it finished
        res = previous | {"schema_version": 1, "preset": cfg.preset} | table.to_json()
        res["diffusion_policy"] = {
            "paper": {
                "task1_error_cm": paper.TASK1_CM[METHOD],
                "task2_success_pct": paper.TASK2_PCT[METHOD],
            },
            "tests_per_object": cfg.plan.tests_per_object,
            "runs": cfg.plan.runs,
            "epochs": cfg.dp.epochs,
            "training": training,
            "receding_horizon": {
                "n_obs_steps": c.n_obs_steps,
                "horizon": c.horizon,
                "n_action_steps": c.n_action_steps,
                "chunks_per_execution": n_chunks(cfg.sim.T, c.n_action_steps),
            },
            "sampler": f"{cfg.dp.sampler} x {cfg.dp.inference_steps}",
            "timing_s": timing | {"tasks": time.perf_counter() - t0 - t_train},
            "objects_done": done,
            "detail": detail,
        }
        write_jsonl(out / TESTS, records)
        write_json(out / "results.json", res)
    return res
