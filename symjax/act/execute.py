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

import numpy as np

from symjax.config import Config
from symjax.library import EffectLibrary
from symjax.planning.astar import PlanParams, PlanResult, plan, resolve_engine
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
    per_test = params or [PlanParams.from_config(cfg.plan)] * len(start_qpos)
    E, allowed = library.for_object(z_o), library.allowed(z_o)
    q = scene.obj_qpos
    qpos = np.array(start_qpos, np.float64)
    episodes = []
    for b in range(len(qpos)):
        p0 = qpos[b, q : q + 3].copy()
        times: list = []
        first = safe_plan(E, allowed, p0, goals[b], per_test[b], times)
        ep = Episode(goals[b], first, z_o=z_o, plans=[(0, None, first)], plan_ms=times)
        ep.positions.append(p0)
        ep.predicted.append(p0)
        episodes.append(ep)
    partial = _partial_fn(cfg.sim.epilogue_points)
    home = scene.home_qpos()  # arm at home; object and target parts are copied in per step
    finished: set[int] = set()

    def tell(done: set[int]) -> None:
        if on_finished is not None and done - finished:
            on_finished(len(done - finished))
        finished.update(done)

    for k in range(cfg.plan.d_max):
        for b, ep in enumerate(episodes):  # drift check, then replan with the depth that is left
            if (
                k > 0
                and ep.next_step() is not None
                and needs_replan(ep.final, ep.plan.positions[ep.cursor], cfg.plan.drift_delta)
            ):
                drift = float(np.linalg.norm(ep.final - ep.plan.positions[ep.cursor]))
                left = dataclasses.replace(per_test[b], d_max=cfg.plan.d_max - k)
                ep.plan, ep.cursor = safe_plan(E, allowed, ep.final, ep.goal, left, ep.plan_ms), 0
                ep.plans.append((k, drift, ep.plan))
                ep.replans += 1
        active = [i for i, ep in enumerate(episodes) if ep.next_step() is not None]
        tell(set(range(len(episodes))) - set(active))
        if not active:
            break
        steps = [episodes[i].next_step() for i in active]
        z_a = np.array([s[0] for s in steps])
        t = np.array([s[1] for s in steps])
        p_now = np.stack([episodes[i].final for i in active])
        traj = controller.trajectory(z_o, z_a, p_now, HOME_CTRL)  # [nA, T, 7]
        ctrl = np.asarray(partial(np.asarray(traj, np.float32), t))
        # every episode runs (inactive ones hold still) so MJX sees one batch shape
        full = np.broadcast_to(HOME_CTRL, (len(qpos),) + ctrl.shape[1:]).copy()
        full[active] = ctrl
        start = np.tile(home, (len(qpos), 1))
        start[:, q : q + 7] = qpos[:, q : q + 7]
        if scene.target_qpos is not None:
            tq = scene.target_qpos
            start[:, tq : tq + 7] = qpos[:, tq : tq + 7]
        roll = engine.run(start, full)
        for j, i in enumerate(active):
            ep = episodes[i]
            qpos[i] = roll.qpos[i]
            ep.positions.append(np.asarray(roll.qpos[i, q : q + 3], np.float64))
            ep.predicted.append(ep.plan.positions[ep.cursor + 1])
            ep.executed.append(tuple(int(x) for x in steps[j]))
            ep.start_qpos.append(start[i].copy())
            ep.ctrls.append(ctrl[j].copy())
            ep.cursor += 1
    tell(set(range(len(episodes))))  # the depth ran out for those still going
    return episodes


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
