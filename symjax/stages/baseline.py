"""Table II / III, Diffusion Policy column: train (or resume) the DP baseline on the exploration
data, then run Task 1 (reposition) and Task 2 (stack) on the preset's task objects and any others
given, on the same seeded tests as `ours` (run r uses test seed r).

Stage `baseline` of `symjax reproduce`, or `symjax baseline dp`. cfg.dp.obs picks the policy:
"image" (the paper's hybrid image policy, method `diffusion_policy`, folder out/dp/) or "lowdim"
(the reference's low-dimensional policy, method `dp_lowdim`, folder out/dp_lowdim/). Writes the
folder (checkpoint, norm, metrics.jsonl), the learning curve out/<folder>_learning_curve.png and
out/results.json with task1_error_cm / task2_success_pct entries {"<object>": {method: {...}}},
merged into an existing results.json: a run of the other variant into the same out keeps its rows.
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

METHOD = "diffusion_policy"  # the image policy, the paper's baseline
METHODS = {"image": METHOD, "lowdim": "dp_lowdim"}  # method key by cfg.dp.obs
FOLDERS = {"image": "dp", "lowdim": "dp_lowdim"}  # training folder by cfg.dp.obs
TESTS = "tests.jsonl"  # every test's record (act.records): start, goal, final, score


def _old_records(out: Path) -> list[dict]:
    """The records of an earlier run into `out` (its other objects and methods are kept)."""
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
    c = cfg.dp
    method, folder = METHODS[c.obs], out / FOLDERS[c.obs]
    t0 = time.perf_counter()
    ds = load_dataset(data)
    check(folder, fingerprint(cfg, ("dp",), ds.manifest))
    policy = train_dp(cfg, ds, folder, progress)
    t_train = time.perf_counter() - t0
    curve = None
    try:
        png = out / f"{folder.name}_learning_curve.png"  # beside results.json, which names it
        title = f"preset {cfg.preset}, {c.obs} observations"
        curve = plot_learning_curve(folder / "metrics.jsonl", png, title).name
    except ImportError as exc:  # matplotlib missing (e.g. a bare GPU box): numbers still count
        print(f"learning curve skipped: {exc}")
    last = read_metrics(folder / "metrics.jsonl")[-1]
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
    redone = {(name, method) for name in names.values()}  # other methods' records are kept
    records = [r for r in _old_records(out) if (r["object"], r.get("method", METHOD)) not in redone]
    timing = {"train": t_train}
    res: dict = {}
    for obj in todo:
        t_obj = time.perf_counter()
        errs, succs = [], []
        n = cfg.plan.tests_per_object
        with tests_progress(progress, cfg.plan.runs * 2 * n, f"{method} tests {names[obj]}"):
            for run in range(cfg.plan.runs):
                r1, r2 = (
                    run_dp_task(cfg, task, obj, policy, n, seed=run, backend=backend)
                    for task in (1, 2)
                )
                errs.append(r1["errors_cm"])
                succs.append(r2["success"])
                for r in (r1, r2):
                    records += with_method(episode_records(r, run), method)
                if run == 0:
                    detail[names[obj]] = {
                        "task1_errors_cm": r1["errors_cm"].round(2).tolist(),
                        "task1_executions": r1["executions"].tolist(),
                        "task2_success": r2["success"].tolist(),
                        "task2_executions": r2["executions"].tolist(),
                    }
        # [runs][tests], for the intervals and the paired tests against ours
        table.add(names[obj], method, {"task1_errors_cm": errs, "task2_success": succs})
        done.append(names[obj])
        timing[names[obj]] = time.perf_counter() - t_obj
        # written after every object: a run cut short keeps the objects it finished
        res = previous | {"schema_version": 1, "preset": cfg.preset} | table.to_json()
        res[method] = {
            "obs": c.obs,
            # the paper's numbers are of the image policy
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
