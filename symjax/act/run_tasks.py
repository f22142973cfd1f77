"""Task 1 / Task 2 on one object: tests, object symbol, batched execution, errors and successes."""

from __future__ import annotations

import contextlib
import contextvars

import numpy as np

from symjax.act.execute import execute
from symjax.act.tasks import task1_tests, task2_tests, task_params
from symjax.config import Config
from symjax.sim.backends import make_engine
from symjax.sim.scene import build_scene
from symjax.train.inference import object_symbol as object_symbol  # the visual z_o of an object

# the progress bar over tests of the enclosing `tests_progress` block (None: no bar)
_BAR: contextvars.ContextVar = contextvars.ContextVar("symjax_tests_bar", default=None)


@contextlib.contextmanager
def tests_progress(enabled: bool, total: int, desc: str):
    """A tqdm bar over `total` tests that every run_episodes inside the block advances, test by
    test as each finishes where the runner says so (`execute`'s on_finished), else batch by
    batch. A block inside another shares the outer bar; nothing when not `enabled`.
    Yields the bar (None when not enabled)."""
    if not enabled or _BAR.get() is not None:
        yield _BAR.get()
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit="test") as bar:
        token = _BAR.set(bar)
        try:
            yield bar
        finally:
            _BAR.reset(token)


def _advance(k: int) -> None:
    bar = _BAR.get()
    if bar is not None:
        bar.update(k)


def run_episodes(
    cfg: Config, task: int, obj: str, n: int, seed: int, backend: str, run_batch, test=None
):
    """The shared shell of every task runner: n seeded tests of `task` on `obj`, batched per scene
    (one scene per target height in Task 2), each batch executed by
    run_batch(scene, engine, qpos [B, nq], tests, rows [B], batch_index) -> episodes with `.final`
    (rows: the batch's indices into `tests`, whose goals it is to reach). test: only test `test`
    of the n, run alone (the results then hold that one test).
    -> {task, object, episodes, tests, errors_cm [n] (Task 1) | success [n] bool (Task 2)}."""
    from symjax.act.tasks import stacked

    rest_z = build_scene(obj).rest_z
    tests = (task1_tests if task == 1 else task2_tests)(cfg, n, seed, rest_z)
    if test is not None:
        tests, n = tests.take([test]), 1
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
            bar = _BAR.get()
            counted = bar.n if bar is not None else 0
            eps = run_batch(scene, engine, qpos, tests, rows, j)
            if bar is not None:  # what the runner did not count itself
                _advance(len(rows) - (bar.n - counted))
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
    test: int | None = None,
) -> dict:
    """n seeded tests of `task` on `obj` planned with object symbol z_o. Task 1 -> errors_cm [n];
    Task 2 -> success [n] bool. Also the episodes, for reports and figures. test: only test
    `test` of the n (a replay of one test of a stage's run), run alone."""

    def run_batch(scene, engine, qpos, tests, rows, _):
        params = task_params(cfg, tests, scene.half_extent, scene.rest_z)
        return execute(
            cfg, scene, engine, controller, library, z_o, qpos, tests.goal[rows],
            [params[i] for i in rows], on_finished=_advance,
        )  # fmt: skip

    out = run_episodes(cfg, task, obj, n, seed, backend, run_batch, test)
    out["z_o"] = z_o
    out["replans"] = np.array([ep.replans for ep in out["episodes"]])
    return out


def run_tests(
    cfg: Config,
    obj: str,
    z_o: int,
    library,
    controller,
    backend: str = "auto",
    tasks=(1, 2),
    progress: bool = False,
) -> dict:
    """Every run (seed 0..runs-1) of `cfg.plan.tests_per_object` tests of each task on `obj`
    (`progress`: a bar over them).

    -> {"task1_errors_cm": [runs, n], "task2_success": [runs, n] bool, "task1_steps" /
    "task2_steps": [runs, n] steps executed (0: the plan was empty), "replans": [f], "plan_ms": [f],
    "episodes": {task: episodes of run 0}} (task keys only for `tasks`)."""
    out: dict = {"replans": [], "plan_ms": [], "episodes": {}}
    n = cfg.plan.tests_per_object
    with tests_progress(progress, cfg.plan.runs * len(tasks) * n, f"tests {obj}"):
        for run in range(cfg.plan.runs):
            for task in tasks:
                r = run_task(cfg, task, obj, z_o, library, controller, n, seed=run, backend=backend)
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


def outcome(cfg: Config, res: dict, i: int, short: bool = False) -> tuple[bool, str]:
    """(success, one line saying so) for test i of a run_task result. Task 1 has no success rule
    in the paper (its score is the error): here a test succeeds when the object ends within the
    planner's goal margin (plan.epsilon); the line also gives the error and, for reference, that
    of doing nothing (the start's distance to the goal). Task 2: stacked or not. short: a line of
    at most ~45 characters (a video caption)."""
    ep = res["episodes"][i]
    if res["task"] == 1:
        err, idle = res["errors_cm"][i], 100 * np.linalg.norm(ep.positions[0] - ep.goal)
        ok = bool(err <= 100 * cfg.plan.epsilon)
        verdict = "reached" if ok else "missed"
        if short:
            return ok, f"{verdict}: error {err:.1f} cm (doing nothing {idle:.1f})"
        return ok, (
            f"{verdict}: error {err:.2f} cm (goal margin {100 * cfg.plan.epsilon:.0f} cm; "
            f"doing nothing: {idle:.2f} cm)"
        )
    ok = bool(res["success"][i])
    left = 100 * np.linalg.norm(ep.final - ep.goal)
    verdict = "stacked" if ok else "not stacked"
    if short:
        return ok, f"{verdict} ({left:.1f} cm from the top of the target)"
    return (
        ok,
        f"{verdict} (ends {left:.2f} cm from the stacking position; doing nothing: not stacked)",
    )
