"""The ceiling of the primitives: greedy predictive sampling with the simulator as the model.

No learning anywhere. From the state a test is in, every candidate execution (primitive x
direction x lift, made by the same exact IK as the exploration and `IkController`) is simulated
in ONE batched rollout from that state, which scores it at every partial time t at once (where the
object is at control point t); the best few (primitive, direction, lift, t) by the task's own score
are re-run in a second batched rollout as the partial executions they are (cut at t, the
epilogue, settling), and the best of those is the step: its outcome is exactly what is executed.
Up to plan.d_max steps, stopping as soon as no candidate beats staying put, on the same seeded
tests and success rules as the other methods (the first `ceiling.tests` of run 0's). What is left
is what the tasks allow with these primitives, one greedy step at a time.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from symjax.act.engines import stage_engines
from symjax.act.execute import PARTIAL_CHUNK, _partial
from symjax.act.oracle import _trajectories
from symjax.act.records import episode_records
from symjax.act.run_tasks import _scored, scene_batches
from symjax.act.tasks import DROP_RANGE, Tests, stacked
from symjax.config import Config
from symjax.sim.primitives import PICK_X, PICK_Y, PRIMITIVES, PUSH
from symjax.validate import check_ceiling

# IK rows per call, padded: one compiled size, and below the size at which XLA splits a batch
# over threads (act.execute.PARTIAL_CHUNK), so a row's path never depends on its batch
ROWS = PARTIAL_CHUNK
MISSED = 1.0  # m added to a Task 2 score that is not stacked: any stack beats any miss


@dataclasses.dataclass
class SimEpisode:
    """One test planned with the simulator: per executed step its (primitive, t), (direction,
    lift), start qpos [nq] and ctrl [T + epilogue, 7]; positions measured, the first the start."""

    goal: np.ndarray
    positions: list = dataclasses.field(default_factory=list)
    executed: list = dataclasses.field(default_factory=list)
    params: list = dataclasses.field(default_factory=list)
    start_qpos: list = dataclasses.field(default_factory=list)
    ctrls: list = dataclasses.field(default_factory=list)
    replans: int = 0

    @property
    def final(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def predicted(self) -> list:
        """What the model predicted after each step: the simulator is the model."""
        return self.positions


def candidates(p: np.ndarray, toward: np.ndarray, cfg: Config, rng) -> tuple[np.ndarray, ...]:
    """The executions tried from object position p [3] with the goal at toward [2]: every
    primitive along the directions `ceiling.aim` around the bearing to the goal and `n_dir` more
    on a uniform grid turned at random, the pick-and-places at every `ceiling.lifts`.
    -> primitive [R] int, direction [R] rad, lift [R] m."""
    c = cfg.ceiling
    bearing = float(np.arctan2(toward[1] - p[1], toward[0] - p[0]))
    grid = (rng.uniform() + np.arange(c.n_dir)) * 2 * np.pi / max(c.n_dir, 1)
    dirs = np.concatenate([bearing + np.asarray(c.aim, float), grid])
    prim = [np.full(len(dirs), PUSH)]
    lift = [np.full(len(dirs), c.lifts[0])]  # a push has no lift
    for pick in (PICK_X, PICK_Y):
        for h in c.lifts:
            prim.append(np.full(len(dirs), pick))
            lift.append(np.full(len(dirs), h))
    n = len(prim)
    return np.concatenate(prim), np.tile(dirs, n), np.concatenate(lift)


def _goal_segment(tests: Tests, i: int, rest_z: float) -> tuple[np.ndarray, float, float]:
    """(xy [2], z_lo, z_hi) of where test i wants the object: Task 1 its goal on the table (any
    height above it while screening: a held object drops straight down); Task 2 the segment above
    resting on the target's top that a plan may end holding it on (the planner's goal_span)."""
    if tests.task == 1:
        return tests.goal[i, :2], rest_z, np.inf
    z = float(tests.target_height[i] + rest_z)
    return tests.target_xy[i], z, z + DROP_RANGE[1]


def screen_scores(pos: np.ndarray, xy: np.ndarray, z_lo: float, z_hi: float) -> np.ndarray:
    """Distance (m) of object positions pos [..., 3] to the vertical segment xy x [z_lo, z_hi]."""
    dz = np.maximum(z_lo - pos[..., 2], 0.0) + np.maximum(pos[..., 2] - z_hi, 0.0)
    return np.hypot(np.linalg.norm(pos[..., :2] - xy, axis=-1), dz)


def final_scores(final: np.ndarray, tests: Tests, i: int, rest_z: float) -> np.ndarray:
    """The task's own score of resting positions final [k, 3] for test i (lower is better): Task 1
    the distance to the goal (m); Task 2 the distance to resting on the target, plus MISSED
    unless the stacking rule holds."""
    if tests.task == 1:
        return np.linalg.norm(final - tests.goal[i], axis=1)
    one = tests.take(np.full(len(final), i))
    pose = np.append(tests.target_xy[i], tests.target_height[i] + rest_z)
    return np.linalg.norm(final - pose, axis=1) + MISSED * ~stacked(final, one, rest_z)


def _at_home(scene, qpos: np.ndarray) -> np.ndarray:
    """qpos [nq] with the arm at home, the object and target where `qpos` has them (every step
    starts so, as in act.execute)."""
    start = scene.home_qpos()
    for part in (scene.obj_qpos, scene.target_qpos):
        if part is not None:
            start[part : part + 7] = qpos[part : part + 7]
    return start


def _trajectories_padded(cfg: Config, p0, half, prim, direction, lift) -> np.ndarray:
    """Exact-IK joint paths [R, T, 7] (act.oracle's, as IkController runs them), in calls of
    ROWS rows (the last padded)."""
    import jax.numpy as jnp

    fn, n = _trajectories(cfg.sim), len(prim)
    pad = -n % ROWS
    fill = lambda x: np.concatenate([x, np.repeat(x[:1], pad, axis=0)])  # noqa: E731
    rows_half = np.broadcast_to(np.asarray(half, np.float32), (n, 3))  # one per row, as IK takes
    args = [fill(np.asarray(p0, np.float32)), fill(rows_half), fill(prim)]
    args += [fill(x.astype(np.float32)) for x in (direction, lift)]
    out = []
    for lo in range(0, n + pad, ROWS):
        out.append(np.asarray(fn(*(jnp.asarray(a[lo : lo + ROWS]) for a in args)), np.float32))
    return np.concatenate(out)[:n]


def _run(members, rows_test, qpos, ctrl):
    """One physics run per engine of rows from qpos [R, nq] with ctrl [R, L, 7], row r on the
    scene of test rows_test[r]; members: per test (scene, engine, which). -> final qpos [R, nq],
    object positions at every control point [R, L, 3]."""
    final = np.empty_like(qpos)
    track = np.empty(ctrl.shape[:2] + (3,))
    engines: dict = {}
    for r, b in enumerate(rows_test):
        engines.setdefault(id(members[b][1]), []).append(r)
    for rows in engines.values():
        rows = np.asarray(rows)
        scene, engine, _ = members[rows_test[rows[0]]]
        which = np.array([members[rows_test[r]][2] for r in rows], np.int64)
        roll = engine.run(qpos[rows], ctrl[rows], which=which)
        final[rows] = roll.qpos
        track[rows] = scene.sensor(roll.sensordata, "object_pos")
    return final, track


def greedy(cfg: Config, tests: Tests, rest_z: float, members: list, qpos: np.ndarray) -> list:
    """Greedy predictive sampling on every test of `tests` at once: members [n] (scene, engine,
    which) and start qpos [n, nq] per test. Each step runs two batched rollouts for all the tests
    still going (the screen, then the re-run of the best `ceiling.keep` per test).
    -> one SimEpisode per test."""
    c, n = cfg.ceiling, len(qpos)
    half = members[0][0].half_extent
    q = members[0][0].obj_qpos
    qpos = np.array(qpos, np.float64)
    eps = [SimEpisode(tests.goal[i], [qpos[i, q : q + 3].copy()]) for i in range(n)]
    score = np.array([final_scores(qpos[i : i + 1, q : q + 3], tests, i, rest_z)[0]
                      for i in range(n)])  # fmt: skip
    going = np.ones(n, bool)
    for k in range(cfg.plan.d_max):
        # a stacked object stays where it is; so does one close enough to its Task 1 goal
        going &= score >= (MISSED if tests.task == 2 else c.tolerance)
        active = np.flatnonzero(going)
        if not len(active):
            break
        # the screen: every candidate of every active test, run in full
        cand, owner, starts = [], [], []
        for i in active:
            rng = np.random.default_rng([c.seed, tests.task, i, k])
            p = qpos[i, q : q + 3]
            xy, _, _ = _goal_segment(tests, i, rest_z)
            prim, direc, lift = candidates(p, xy, cfg, rng)
            cand.append((prim, direc, lift))
            owner.append(np.full(len(prim), i))
            starts.append(np.tile(_at_home(members[i][0], qpos[i]), (len(prim), 1)))
        prim, direc, lift = (np.concatenate(x) for x in zip(*cand, strict=True))
        owner, starts = np.concatenate(owner), np.concatenate(starts)
        p0 = starts[:, q : q + 3]
        traj = _trajectories_padded(cfg, p0, half, prim, direc, lift)
        _, track = _run(members, owner, starts, traj)
        # the re-run: each test's best rows, cut at their best t, as partial executions
        chosen, cut = [], []
        for i in active:
            rows = np.flatnonzero(owner == i)
            xy, z_lo, z_hi = _goal_segment(tests, i, rest_z)
            s = screen_scores(track[rows], xy, z_lo, z_hi)
            s[:, : cfg.plan.min_t - 1] = np.inf
            best_t = s.argmin(axis=1)
            top = np.argsort(s[np.arange(len(rows)), best_t], kind="stable")[: c.keep]
            chosen += rows[top].tolist()
            cut += (best_t[top] + 1).tolist()  # sensordata index t - 1 is control point t
        chosen, cut = np.asarray(chosen), np.asarray(cut)
        ctrl = _partial(cfg.sim.epilogue_points, traj[chosen], cut, PARTIAL_CHUNK)
        final, _ = _run(members, owner[chosen], starts[chosen], ctrl)
        for i in active:
            rows = np.flatnonzero(owner[chosen] == i)
            s = final_scores(final[rows, q : q + 3], tests, i, rest_z)
            j = rows[int(np.argmin(s))]
            if s.min() >= score[i] - 1e-4:  # nothing beats staying put
                going[i] = False
                continue
            r, ep = chosen[j], eps[i]
            score[i] = s.min()
            qpos[i] = final[j]
            ep.positions.append(final[j, q : q + 3].copy())
            ep.executed.append((int(prim[r]), int(cut[j])))
            ep.params.append((float(direc[r] % (2 * np.pi)), float(lift[r]) * (prim[r] != PUSH)))
            ep.start_qpos.append(starts[r].copy())
            ep.ctrls.append(ctrl[j].copy())
    return eps


def run_task(cfg: Config, task: int, obj: str, backend: str = "auto") -> dict:
    """The first `ceiling.tests` of run 0's seeded tests of `task` on `obj`, planned and executed
    with the simulator -> run_tasks' result layout ({task, object, tests, episodes, errors_cm [n]
    | success [n]})."""
    check_ceiling(cfg)
    n = min(cfg.ceiling.tests, cfg.plan.tests_per_object)
    tests, rest_z, batches = scene_batches(cfg, task, obj, cfg.plan.tests_per_object, seed=0)
    tests = tests.take(np.arange(n))
    members, qpos = [None] * n, [None] * n
    scenes = [scene for scene, _, _ in batches]
    for (scene, rows, start), (engine, which) in zip(
        batches, stage_engines(scenes, cfg.sim.n_sub, backend), strict=True
    ):
        for i, q in zip(rows, start, strict=True):
            if i < n:
                members[i], qpos[i] = (scene, engine, which), q
    eps = greedy(cfg, tests, rest_z, members, np.stack(qpos))
    return _scored(task, obj, tests, rest_z, eps)


def run_tests(cfg: Config, obj: str, backend: str = "auto", tasks=(1, 2)) -> dict:
    """Both tasks on `obj` in the layout of run_tasks.run_tests (one run): {"task1_errors_cm"
    [1, n], "task2_success" [1, n], "task1_steps" / "task2_steps" [1, n], "records"}; each
    record's step also names its primitive, direction (rad) and lift (m)."""
    out: dict = {"records": [], "episodes": {}}
    for task in tasks:
        r = run_task(cfg, task, obj, backend)
        key = "task1_errors_cm" if task == 1 else "task2_success"
        out[key] = np.asarray(r["errors_cm" if task == 1 else "success"])[None]
        out[f"task{task}_steps"] = np.array([[len(ep.executed) for ep in r["episodes"]]])
        out["episodes"][task] = r["episodes"]
        for rec, ep in zip(episode_records(r, 0), r["episodes"], strict=True):
            for step, (p, _), (d, h) in zip(rec["steps"], ep.executed, ep.params, strict=True):
                step.update(primitive=PRIMITIVES[p], direction=round(d, 4), lift=round(h, 4))
            out["records"].append(rec)
    return out
