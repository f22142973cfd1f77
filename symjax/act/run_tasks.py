"""Task 1 / Task 2 on one object: tests, object symbol, batched execution, errors and successes."""

from __future__ import annotations

import numpy as np

from symjax.act.execute import execute
from symjax.act.tasks import task1_tests, task2_tests, task_params
from symjax.config import Config
from symjax.sim.backends import make_engine
from symjax.sim.scene import build_scene


def object_symbol(trained, obj: str, cfg: Config, seed_index: int = 0) -> int:
    """z_o of an object from its depth image through the trained object encoder (visual symbol)."""
    from symjax.fewshot import visual_logits
    from symjax.models.bottleneck import binarize, bits_to_int

    logits = visual_logits(trained, cfg, [obj], seed_index)
    return int(np.asarray(bits_to_int(binarize(logits)))[0])


def run_episodes(cfg: Config, task: int, obj: str, n: int, seed: int, backend: str, run_batch):
    """The shared shell of every task runner: n seeded tests of `task` on `obj`, batched per scene
    (one scene per target height in Task 2), each batch executed by
    run_batch(scene, engine, qpos [B, nq], tests, rows [B], batch_index) -> episodes with `.final`
    (rows: the batch's indices into `tests`, whose goals it is to reach).
    -> {task, object, episodes, tests, errors_cm [n] (Task 1) | success [n] bool (Task 2)}."""
    from symjax.act.tasks import stacked

    rest_z = build_scene(obj).rest_z
    tests = (task1_tests if task == 1 else task2_tests)(cfg, n, seed, rest_z)
    heights = [None] if task == 1 else sorted(set(tests.target_height.tolist()))
    episodes = [None] * n
    for j, h in enumerate(heights):
        rows = np.arange(n) if h is None else np.nonzero(tests.target_height == h)[0]
        scene = build_scene(obj, h)
        engine = make_engine(scene, cfg.sim.n_sub, backend)
        try:
            qpos = np.stack(
                [
                    scene.home_qpos(tests.start[i], None if h is None else tests.target_xy[i])
                    for i in rows
                ]
            )
            eps = run_batch(scene, engine, qpos, tests, rows, j)
        finally:
            engine.close()
        for i, ep in zip(rows, eps, strict=True):
            episodes[i] = ep
    final = np.stack([ep.final for ep in episodes])
    out = {"task": task, "object": obj, "episodes": episodes, "tests": tests}
    if task == 1:
        out["errors_cm"] = 100 * np.linalg.norm(final - tests.goal, axis=1)
    else:
        out["success"] = stacked(final, tests, rest_z)
    return out


def run_task(
    cfg: Config,
    task: int,
    obj: str,
    z_o: int,
    library,
    controller,
    n: int,
    seed: int,
    backend: str = "auto",
) -> dict:
    """n seeded tests of `task` on `obj` planned with object symbol z_o. Task 1 -> errors_cm [n];
    Task 2 -> success [n] bool. Also the episodes, for reports and figures."""

    def run_batch(scene, engine, qpos, tests, rows, _):
        params = task_params(cfg, tests, scene.half_extent, scene.rest_z)
        return execute(
            cfg, scene, engine, controller, library, z_o, qpos, tests.goal[rows],
            [params[i] for i in rows],
        )  # fmt: skip

    out = run_episodes(cfg, task, obj, n, seed, backend, run_batch)
    out["z_o"] = z_o
    out["replans"] = np.array([ep.replans for ep in out["episodes"]])
    return out


def run_tests(
    cfg: Config, obj: str, z_o: int, library, controller, backend: str = "auto", tasks=(1, 2)
) -> dict:
    """Every run (seed 0..runs-1) of `cfg.plan.tests_per_object` tests of each task on `obj`.

    -> {"task1_errors_cm": [runs, n], "task2_success": [runs, n] bool, "task1_steps" /
    "task2_steps": [runs, n] steps executed (0: the plan was empty), "replans": [f], "plan_ms": [f],
    "episodes": {task: episodes of run 0}} (task keys only for `tasks`)."""
    out: dict = {"replans": [], "plan_ms": [], "episodes": {}}
    for run in range(cfg.plan.runs):
        for task in tasks:
            r = run_task(
                cfg,
                task,
                obj,
                z_o,
                library,
                controller,
                cfg.plan.tests_per_object,
                seed=run,
                backend=backend,
            )
            if task == 1:
                out.setdefault("task1_errors_cm", []).append(r["errors_cm"])
            else:
                out.setdefault("task2_success", []).append(r["success"])
            # a test whose first plan is empty executes no step: the robot did nothing
            steps = [len(ep.executed) for ep in r["episodes"]]
            out.setdefault(f"task{task}_steps", []).append(steps)
            out["replans"] += r["replans"].tolist()
            out["plan_ms"] += [t for ep in r["episodes"] for t in ep.plan_ms]
            if run == 0:
                out["episodes"][task] = r["episodes"]
    for key in ("task1_errors_cm", "task2_success", "task1_steps", "task2_steps"):
        if key in out:
            out[key] = np.stack(out[key])
    return out
