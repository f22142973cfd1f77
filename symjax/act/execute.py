"""Plan execution: CNMP trajectories cut at t plus the epilogue, batched physics, drift replans.

Between two steps the arm is put back at its home pose with the object where the last step left it
(the epilogue has already opened the gripper and lifted the tool clear), so every generated
trajectory starts, like every demonstration, from home.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from symjax.config import Config
from symjax.library import EffectLibrary
from symjax.planning.astar import PlanParams, PlanResult, plan, resolve_engine
from symjax.sim.engine_cpu import CpuEngine
from symjax.sim.engine_mjx import MjxEngine
from symjax.sim.scene import HOME_CTRL, Scene


@dataclasses.dataclass
class Episode:
    """What happened in one test: the steps executed, where the object was after each, replans."""

    goal: np.ndarray
    plan: PlanResult
    executed: list = dataclasses.field(default_factory=list)  # [(z_a, t)]
    z_o: int | None = None  # the object symbol every step was planned with
    # every plan the episode made, the first and each replan: (steps executed before it, the
    # drift that caused it in m (None for the first), the PlanResult)
    plans: list = dataclasses.field(default_factory=list)
    positions: list = dataclasses.field(default_factory=list)  # measured, first = start
    predicted: list = dataclasses.field(default_factory=list)  # library prediction after each step
    replans: int = 0
    cursor: int = 0
    plan_ms: list = dataclasses.field(default_factory=list)  # wall time of each (re)plan
    # per executed step, for replays and videos: the qpos it started from [nq] and its ctrl
    # [T + epilogue, 7] (the arm at home, the object where the previous step left it)
    start_qpos: list = dataclasses.field(default_factory=list)
    ctrls: list = dataclasses.field(default_factory=list)
    stopped: int | None = None  # steps executed when it stopped at the task's end state

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]

    def next_step(self):
        return self.plan.steps[self.cursor] if self.cursor < len(self.plan.steps) else None


@functools.lru_cache(maxsize=4)
def _partial_fn(n_epilogue: int):
    import jax

    from symjax.sim.primitives import partial_execution

    return jax.jit(jax.vmap(lambda c, t: partial_execution(c, t, n_epilogue)))


def safe_plan(
    E, allowed, start, goal, params: PlanParams, times: list | None = None, engine: str = "auto"
) -> PlanResult:
    """plan(), except that a start the planner refuses (e.g. the object fell off the planning area)
    ends the episode with an empty plan that says why, instead of aborting the whole batch.
    The planning wall time (ms) is appended to `times`. engine: `astar.ENGINES` (checked first:
    an unknown one is an error, not an unplanned episode)."""
    resolve_engine(engine)
    t0 = time.perf_counter()
    try:
        return plan(E, allowed, start, goal, params, engine)
    except ValueError as exc:
        start = np.asarray(start, np.float64)
        return PlanResult(
            [],
            start[None],
            False,
            float(np.linalg.norm(start - goal)),
            0.0,
            0,
            f"not planned: {exc}",
        )
    finally:
        if times is not None:
            times.append(1000 * (time.perf_counter() - t0))


def needs_replan(measured: np.ndarray, expected: np.ndarray, delta: float) -> bool:
    """The drift test before a step: has the object left the library's prediction by more than
    delta?"""
    return bool(np.linalg.norm(np.asarray(measured) - np.asarray(expected)) > delta)


class Controller(Protocol):
    """What executes an action symbol: the CNMP (train.inference) or exact IK (act.oracle). One
    whose class sets `needs_shape = True` (exact IK) is also given, as keywords, each row's
    object half extents (half_extent [B, 3]) and job (groups [B]), so that one call serves
    every object."""

    def trajectory(self, z_o, z_a, p0, theta0_raw) -> np.ndarray:
        """Joint trajectories [B, T, 7] of action symbols z_a [B] from object positions p0."""
        ...


@dataclasses.dataclass
class Job:
    """A batch of tests for `execute_jobs`: rows start_qpos [B, nq] / goals [B, 3] on `scene`,
    scene `which` of `engine`, planned with object symbol z_o over `library` and executed by
    `controller`; params: per test, the planner's settings (default: cfg.plan's for all);
    stop: positions [B, 3] -> [B] bool, which tests have reached the task's end state (Task 2:
    the object rests on its target) and execute nothing more, as the simulator ceiling's."""

    scene: Scene
    engine: CpuEngine | MjxEngine | None
    controller: Controller
    library: EffectLibrary
    z_o: int
    start_qpos: np.ndarray
    goals: np.ndarray
    params: list | None = None
    which: int = 0
    stop: Callable[[np.ndarray], np.ndarray] | None = None


# Rows of the partial execution per call when jobs step together. XLA's vmapped epilogue IK
# rounds differently (up to ~5e-7 rad) once a batch is large enough to be split over threads
# (here somewhere between 65 and 96 rows): in batches of up to 65 every row comes out the same
# whatever the batch, so padding to 32 gives each row the value it had in its own scene's batch.
PARTIAL_CHUNK = 32


def _partial(n_epilogue: int, traj: np.ndarray, t: np.ndarray, chunk: int | None) -> np.ndarray:
    """Partial executions [n, T + epilogue, 7] of trajectories traj [n, T, 7] cut at t [n]: in
    one call (chunk None), else in calls of `chunk` rows padded (one compiled size)."""
    fn = _partial_fn(n_epilogue)
    traj = np.asarray(traj, np.float32)
    if chunk is None:
        return np.asarray(fn(traj, t))
    out = []
    for lo in range(0, len(traj), chunk):
        x, tt = traj[lo : lo + chunk], t[lo : lo + chunk]
        pad = chunk - len(x)
        x = np.pad(x, ((0, pad), (0, 0), (0, 0)), mode="edge")
        out.append(np.asarray(fn(x, np.pad(tt, (0, pad), mode="edge")))[: chunk - pad])
    return np.concatenate(out)


def execute_jobs(
    cfg: Config,
    jobs: list[Job],
    on_finished: Callable[[int], None] | None = None,
    run_idle: bool | None = None,
    partial_chunk: int | None = PARTIAL_CHUNK,
) -> list[list[Episode]]:
    """Plan and execute every test of every job, all stepping together: per step one controller
    call per distinct controller (z_o per row) and one physics run per distinct engine (each row
    on its job's scene). on_finished(k) is told each time k more episodes have nothing left to
    execute (progress). run_idle: also run the tests that are done, holding still (MJX engines
    always do, to see one batch shape; their results are discarded). partial_chunk: rows per
    partial-execution call (PARTIAL_CHUNK); a job with more active tests, or every job when
    None, gets a call of its own, as when each scene ran alone. Returns, per job, one Episode per
    test."""
    episodes, qpos, plans = [], [], []
    for job in jobs:
        per_test = job.params or [PlanParams.from_config(cfg.plan)] * len(job.start_qpos)
        E, allowed = job.library.for_object(job.z_o), job.library.allowed(job.z_o)
        q = job.scene.obj_qpos
        qpos.append(np.array(job.start_qpos, np.float64))
        plans.append((E, allowed, per_test))
        eps = []
        for b in range(len(qpos[-1])):
            p0 = qpos[-1][b, q : q + 3].copy()
            times: list = []
            first = safe_plan(E, allowed, p0, job.goals[b], per_test[b], times)
            ep = Episode(job.goals[b], first, z_o=job.z_o, plans=[(0, None, first)], plan_ms=times)
            ep.positions.append(p0)
            ep.predicted.append(p0)
            eps.append(ep)
        episodes.append(eps)
    everyone = {(j, i) for j, eps in enumerate(episodes) for i in range(len(eps))}
    finished: set = set()

    def tell(done: set) -> None:
        if on_finished is not None and done - finished:
            on_finished(len(done - finished))
        finished.update(done)

    for k in range(cfg.plan.d_max):
        for j, eps in enumerate(episodes):  # drift check, then replan with the depth that is left
            E, allowed, per_test = plans[j]
            halt = _at_end(jobs[j], eps) if k > 0 else np.zeros(len(eps), bool)
            for b, ep in enumerate(eps):
                if halt[b] and ep.next_step() is not None:  # done: nothing more to execute
                    ep.stopped, ep.cursor = k, len(ep.plan.steps)
                    continue
                if (
                    k > 0
                    and ep.next_step() is not None
                    and needs_replan(ep.final, ep.plan.positions[ep.cursor], cfg.plan.drift_delta)
                ):
                    drift = float(np.linalg.norm(ep.final - ep.plan.positions[ep.cursor]))
                    left = dataclasses.replace(per_test[b], d_max=cfg.plan.d_max - k)
                    ep.plan = safe_plan(E, allowed, ep.final, ep.goal, left, ep.plan_ms)
                    ep.cursor = 0
                    ep.plans.append((k, drift, ep.plan))
                    ep.replans += 1
        active = [(j, i) for j, eps in enumerate(episodes) for i, ep in enumerate(eps)
                  if ep.next_step() is not None]  # fmt: skip
        tell(everyone - set(active))
        if not active:
            break
        steps = {a: episodes[a[0]][a[1]].next_step() for a in active}
        ctrl = _controls(cfg, jobs, episodes, active, steps, partial_chunk)
        for engine_jobs in _by_identity(range(len(jobs)), lambda j: jobs[j].engine):
            engine = jobs[engine_jobs[0]].engine
            idle = run_idle if run_idle is not None else isinstance(engine, MjxEngine)
            _step_physics(jobs, engine_jobs, episodes, qpos, steps, ctrl, idle)
    tell(everyone)  # the depth ran out for those still going
    return episodes


def _at_end(job: Job, eps: list[Episode]) -> np.ndarray:
    """[B] bool: which of the job's tests have reached the task's end state (job.stop)."""
    if job.stop is None or not eps:
        return np.zeros(len(eps), bool)
    return np.asarray(job.stop(np.stack([ep.final for ep in eps])), bool)


def _by_identity(items, key) -> list[list]:
    """items grouped by the identity of key(item), in order of first appearance."""
    groups: dict = {}
    for x in items:
        groups.setdefault(id(key(x)), []).append(x)
    return list(groups.values())


def _controls(cfg: Config, jobs, episodes, active, steps, chunk: int | None) -> dict:
    """{(job, test): partial execution [T + epilogue, 7]} of every active test's next step: one
    controller call per distinct controller (the CNMP's rows do not depend on the batch; exact
    IK computes each job's rows as that job alone would), the partial executions in chunks
    (`_partial`, PARTIAL_CHUNK)."""
    traj = {}
    for rows in _by_identity(active, lambda a: jobs[a[0]].controller):
        z_o = np.array([jobs[j].z_o for j, _ in rows])
        z_a = np.array([steps[a][0] for a in rows])
        p_now = np.stack([episodes[j][i].final for j, i in rows])
        controller = jobs[rows[0][0]].controller
        shape = {}
        if getattr(controller, "needs_shape", False):
            shape["half_extent"] = np.stack([jobs[j].scene.half_extent for j, _ in rows])
            shape["groups"] = np.array([j for j, _ in rows])
        out = controller.trajectory(z_o, z_a, p_now, HOME_CTRL, **shape)  # [n, T, 7]
        traj.update(zip(rows, np.asarray(out, np.float32), strict=True))
    per_job = _by_identity(active, lambda a: jobs[a[0]])
    alone = [rows for rows in per_job if chunk is None or len(rows) > chunk]
    shared = [a for rows in per_job if chunk is not None and len(rows) <= chunk for a in rows]
    ctrl = {}
    for rows, size in [(rows, None) for rows in alone] + [(shared, chunk)] * bool(shared):
        t = np.array([steps[a][1] for a in rows])
        cut = _partial(cfg.sim.epilogue_points, np.stack([traj[a] for a in rows]), t, size)
        ctrl.update(zip(rows, cut, strict=True))
    return ctrl


def _step_physics(jobs, members, episodes, qpos, steps, ctrl, idle: bool) -> None:
    """One physics run of the active tests (`idle`: of every test, the others holding still) of
    the jobs `members` (one engine), from their last qpos with the arm at home. Records the step
    on the active episodes. Rows are independent, so which others run changes no result."""
    width = next(iter(ctrl.values())).shape
    starts, fulls, which = [], [], []
    for j in members:
        scene, n = jobs[j].scene, len(qpos[j])
        start = np.tile(scene.home_qpos(), (n, 1))  # arm at home; object and target copied in
        for part in (scene.obj_qpos, scene.target_qpos):
            if part is not None:
                start[:, part : part + 7] = qpos[j][:, part : part + 7]
        full = np.broadcast_to(HOME_CTRL, (n,) + width).copy()
        for i in range(n):
            if (j, i) in ctrl:
                full[i] = ctrl[(j, i)]
        starts.append(start)
        fulls.append(full)
        which.append(np.full(n, jobs[j].which, np.int64))
    start, full, which = np.concatenate(starts), np.concatenate(fulls), np.concatenate(which)
    keys = [(j, i) for j in members for i in range(len(qpos[j]))]
    run = np.array([idle or key in ctrl for key in keys])
    if not run.any():  # every test of this engine's jobs has ended
        return
    start, full, which = start[run], full[run], which[run]
    ran = [key for key, r in zip(keys, run, strict=True) if r]
    row = {key: r for r, key in enumerate(ran)}  # (job, test) -> its row in this run
    engine = jobs[members[0]].engine
    # stand-in engines of one scene need not take `which`
    roll = engine.run(start, full) if not which.any() else engine.run(start, full, which=which)
    for j in members:
        q = jobs[j].scene.obj_qpos
        for i in range(len(qpos[j])):
            if (j, i) not in ctrl:
                continue
            ep, r = episodes[j][i], row[(j, i)]
            qpos[j][i] = roll.qpos[r]
            ep.positions.append(np.asarray(roll.qpos[r, q : q + 3], np.float64))
            ep.predicted.append(ep.plan.positions[ep.cursor + 1])
            ep.executed.append(tuple(int(x) for x in steps[(j, i)]))
            ep.start_qpos.append(start[r].copy())
            ep.ctrls.append(ctrl[(j, i)].copy())
            ep.cursor += 1


def execute(
    cfg: Config,
    scene: Scene,
    engine,
    controller,
    library: EffectLibrary,
    z_o: int,
    start_qpos: np.ndarray,
    goals: np.ndarray,
    params: list[PlanParams] | None = None,
    on_finished: Callable[[int], None] | None = None,
) -> list[Episode]:
    """Plan and execute one test per row of start_qpos [B, nq] / goals [B, 3], all episodes of the
    batch stepping together through the physics engine. params: per test, the planner's settings
    (obstacles, goal segment; default: cfg.plan's for all). on_finished(k) is told each time k
    more episodes have nothing left to execute (progress). Returns one Episode per test."""
    job = Job(scene, engine, controller, library, z_o, start_qpos, goals, params)
    return execute_jobs(cfg, [job], on_finished)[0]


def _cm(a, b) -> float:
    return 100 * float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


def episode_lines(ep: Episode, T: int, primitives: dict | None = None) -> list[str]:
    """The episode step by step, for people: each plan (the first and every replan, with the
    drift that caused it), then each step executed under it: its symbols, the control point t of
    T it was cut at, where the library predicted the object and where it ended up.
    primitives: {z_a: the primitive its training rows mostly ran} (Agent.action_primitives)."""

    def xyz(p) -> str:
        return "[" + " ".join(f"{v:.3f}" for v in p) + "]"

    plans = {k: (i, drift, res) for i, (k, drift, res) in enumerate(ep.plans)}
    lines = []
    for k in range(len(ep.executed) + 1):
        if k in plans:
            i, drift, res = plans[k]
            ms = f", {ep.plan_ms[i]:.1f} ms" if i < len(ep.plan_ms) else ""
            head = (
                "plan:"
                if drift is None
                else f"replan after step {k} (the object is {100 * drift:.1f} cm from the "
                "library's prediction):"
            )
            lines.append(
                f"{head} {res.message} ({len(res.steps)} steps, predicted to end "
                f"{100 * res.distance:.1f} cm from the goal, {res.expansions} expansions{ms})"
            )
        if k == len(ep.executed):
            break
        z_a, t = ep.executed[k]
        name = (primitives or {}).get(z_a)
        sym = f"z_o={ep.z_o} z_a={z_a}" + (f" ({name})" if name else "")
        pred, got = ep.predicted[k + 1], ep.positions[k + 1]
        lines.append(
            f"  step {k + 1}: {sym} t={t}/{T}  predicted {xyz(pred)}  reached {xyz(got)}  "
            f"({_cm(pred, got):.1f} cm apart; {_cm(got, ep.goal):.1f} cm from the goal)"
        )
    if not ep.executed:
        lines.append("  nothing executed")
    return lines
