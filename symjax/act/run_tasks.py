"""Task 1 / Task 2 runners: tests, object symbol, execution per scene or per stage, scores."""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools

import numpy as np

from symjax.act.engines import stage_engines
from symjax.act.execute import Controller, Job, execute_jobs
from symjax.act.records import episode_records
from symjax.act.tasks import make_tests, stacked, task_params
from symjax.config import Config
from symjax.library import EffectLibrary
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


def scene_batches(cfg: Config, task: int, obj: str, n: int, seed: int, test: int | None = None):
    """The n seeded tests of `task` on `obj` (test: only that one of them), split per scene (one
    per target height in Task 2) -> (tests, rest_z, [(scene, rows [b] into tests, start qpos
    [b, nq])])."""
    base = build_scene(obj)
    rest_z = base.rest_z
    tests = make_tests(cfg, task, n, seed, base)
    if test is not None:
        tests, n = tests.take([test]), 1
    heights = [None] if task == 1 else sorted(set(tests.target_height.tolist()))
    out = []
    for h in heights:
        rows = np.arange(n) if h is None else np.nonzero(tests.target_height == h)[0]
        scene = build_scene(obj, h)
        qpos = [scene.home_qpos(tests.start[i], None if h is None else tests.target_xy[i])
                for i in rows]  # fmt: skip
        out.append((scene, rows, np.stack(qpos)))
    return tests, rest_z, out


def _scored(task: int, obj: str, tests, rest_z: float, episodes: list) -> dict:
    """{task, object, episodes, tests, errors_cm [n] (Task 1) | success [n] bool (Task 2)}."""
    final = np.stack([ep.final for ep in episodes])
    out = {"task": task, "object": obj, "episodes": episodes, "tests": tests}
    if task == 1:
        out["errors_cm"] = 100 * np.linalg.norm(final - tests.goal, axis=1)
    else:
        out["success"] = stacked(final, tests, rest_z)
    return out


def run_episodes(cfg: Config, task: int, obj: str, n: int, seed: int, backend: str, run_batch):
    """The shared shell of every task runner: n seeded tests of `task` on `obj`, batched per scene
    (one scene per target height in Task 2), each batch executed by
    run_batch(scene, engine, qpos [B, nq], tests, rows [B], batch_index) -> episodes with `.final`
    (rows: the batch's indices into `tests`, whose goals it is to reach).
    -> {task, object, episodes, tests, errors_cm [n] (Task 1) | success [n] bool (Task 2)}."""
    tests, rest_z, batches = scene_batches(cfg, task, obj, n, seed)
    episodes = [None] * n
    for j, (scene, rows, qpos) in enumerate(batches):
        engine = make_engine(scene, cfg.sim.n_sub, backend)
        try:
            bar = _BAR.get()
            counted = bar.n if bar is not None else 0
            eps = run_batch(scene, engine, qpos, tests, rows, j)
            if bar is not None:  # what the runner did not count itself
                _advance(len(rows) - (bar.n - counted))
        finally:
            engine.close()
        for i, ep in zip(rows, eps, strict=True):
            episodes[i] = ep
    return _scored(task, obj, tests, rest_z, episodes)


@dataclasses.dataclass(frozen=True)
class Spec:
    """What one run_task call runs: n tests of `task` on `obj` seeded `seed`, planned with object
    symbol z_o over `library` and executed by `controller`."""

    task: int
    obj: str
    z_o: int
    library: EffectLibrary
    controller: Controller
    n: int
    seed: int
    test: int | None = None  # only this test of the n (a replay of one test of a stage's run)

    @property
    def size(self) -> int:
        return self.n if self.test is None else 1


BATCHING = ("stage", "scene")


def run_specs(cfg: Config, specs: list[Spec], backend: str = "auto", batching: str = "stage"):
    """Every spec's tests -> one run_task result per spec. batching "stage": all of them step
    together (one execute_jobs call; the scenes of one state layout share a cached engine);
    "scene": one execute call per spec and scene, each on an engine built for it, every test
    running each step (the way the stages ran before). Both give the same results."""
    if batching not in BATCHING:
        raise ValueError(f"unknown batching {batching!r}: choose {', '.join(BATCHING)}")
    made = [scene_batches(cfg, s.task, s.obj, s.n, s.seed, s.test) for s in specs]
    jobs, where = [], []  # where: per job, (spec index, rows)
    for k, (s, (tests, rest_z, batches)) in enumerate(zip(specs, made, strict=True)):
        for scene, rows, qpos in batches:
            params = task_params(cfg, tests, scene.half_extent, rest_z)
            penalty = s.library.penalty(s.z_o, cfg.plan.risk_weight)
            if penalty:  # the planner prefers the actions its library predicts well
                params = [dataclasses.replace(p, action_penalty=penalty) for p in params]
            # Task 2's end state, the success rule: the object rests on its target
            stop = (functools.partial(stacked, tests=tests.take(rows), rest_z=rest_z)
                    if s.task == 2 else None)  # fmt: skip
            job = Job(scene, None, s.controller, s.library, s.z_o, qpos, tests.goal[rows],
                      [params[i] for i in rows], stop=stop)  # fmt: skip
            jobs.append(job)
            where.append((k, rows))
    if batching == "stage":
        engines = stage_engines([job.scene for job in jobs], cfg.sim.n_sub, backend)
        jobs = [
            dataclasses.replace(job, engine=e, which=w)
            for job, (e, w) in zip(jobs, engines, strict=True)
        ]
        done = execute_jobs(cfg, jobs, on_finished=_advance)
    else:
        done = []
        for job in jobs:
            engine = make_engine(job.scene, cfg.sim.n_sub, backend)
            try:
                one = [dataclasses.replace(job, engine=engine)]
                done += execute_jobs(cfg, one, _advance, run_idle=True, partial_chunk=None)
            finally:
                engine.close()
    episodes = [[None] * s.size for s in specs]
    for (k, rows), eps in zip(where, done, strict=True):
        for i, ep in zip(rows, eps, strict=True):
            episodes[k][i] = ep
    out = []
    for s, (tests, rest_z, _), eps in zip(specs, made, episodes, strict=True):
        r = _scored(s.task, s.obj, tests, rest_z, eps)
        r["z_o"] = s.z_o
        r["replans"] = np.array([ep.replans for ep in eps])
        out.append(r)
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
    batching: str = "scene",
    test: int | None = None,
) -> dict:
    """n seeded tests of `task` on `obj` planned with object symbol z_o. Task 1 -> errors_cm [n];
    Task 2 -> success [n] bool. Also the episodes, for reports and figures. test: only test
    `test` of the n (a replay of one test of a stage's run), run alone."""
    spec = Spec(task, obj, z_o, library, controller, n, seed, test)
    return run_specs(cfg, [spec], backend, batching)[0]


def run_stage(
    cfg: Config,
    agents: list[tuple],
    backend: str = "auto",
    tasks=(1, 2),
    progress: bool = False,
    batching: str = "stage",
) -> list[dict]:
    """run_tests for every (obj, z_o, library, controller) of `agents`, all their tests (every
    run, task and object) executed together (`batching`: run_specs') -> one run_tests result
    each, in order."""
    n = cfg.plan.tests_per_object
    specs = [
        Spec(task, obj, z_o, lib, ctl, n, seed=run)
        for obj, z_o, lib, ctl in agents
        for run in range(cfg.plan.runs)
        for task in tasks
    ]
    desc = f"tests {agents[0][0]}" if len(agents) == 1 else "tests"
    with tests_progress(progress, len(specs) * n, desc):
        results = iter(run_specs(cfg, specs, backend, batching))
    out = []
    for _ in agents:
        o: dict = {"replans": [], "plan_ms": [], "episodes": {}}
        for run in range(cfg.plan.runs):
            for task in tasks:
                r = next(results)
                if task == 1:
                    o.setdefault("task1_errors_cm", []).append(r["errors_cm"])
                else:
                    o.setdefault("task2_success", []).append(r["success"])
                # a test whose first plan is empty executes no step: the robot did nothing
                steps = [len(ep.executed) for ep in r["episodes"]]
                o.setdefault(f"task{task}_steps", []).append(steps)
                o["replans"] += r["replans"].tolist()
                o["plan_ms"] += [t for ep in r["episodes"] for t in ep.plan_ms]
                o.setdefault("records", []).extend(episode_records(r, run))
                if run == 0:
                    o["episodes"][task] = r["episodes"]
        for key in ("task1_errors_cm", "task2_success", "task1_steps", "task2_steps"):
            if key in o:
                o[key] = np.stack(o[key])
        out.append(o)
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
    batching: str = "scene",
) -> dict:
    """Every run (seed 0..runs-1) of `cfg.plan.tests_per_object` tests of each task on `obj`
    (`progress`: a bar over them).

    -> {"task1_errors_cm": [runs, n], "task2_success": [runs, n] bool, "task1_steps" /
    "task2_steps": [runs, n] steps executed (0: the plan was empty), "replans": [f], "plan_ms": [f],
    "episodes": {task: episodes of run 0}, "records": every test's record (act.records)} (task
    keys only for `tasks`)."""
    agents = [(obj, z_o, library, controller)]
    return run_stage(cfg, agents, backend, tasks, progress, batching)[0]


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
