"""What each `symjax` command does with its parsed flags: build a Run and call the stage, or load
an agent and use it; then print its lines."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from symjax.act.agent import load_agent
from symjax.act.execute import episode_lines
from symjax.act.run_tasks import object_symbol, outcome, run_task
from symjax.bench import run_bench
from symjax.config import Config
from symjax.data.dataset import DatasetError
from symjax.fewshot import categorise
from symjax.io import write_json
from symjax.lock import LockError
from symjax.render import gl_available, no_gl_notice, render_videos
from symjax.sim.backends import BackendError
from symjax.sim.objects import MJCF_DIR, ObjectError, resolve_object
from symjax.sim.scene import SceneError, build_scene
from symjax.stages import check, compare
from symjax.stages.baseline import METHODS
from symjax.stages.paper import EFFECT_ERROR_CM
from symjax.stages.registry import STAGES
from symjax.stages.reproduce import reproduce as run_reproduce
from symjax.stages.run import Run, StageError
from symjax.train.loop import TrainingError
from symjax.validate import check_timestep, check_values
from symjax.viewer import ViewerError, display_problem, trajectory, view

# ConfigError, ObjectError, AgentError, TaskError, ViewerError are ValueErrors
ERRORS = (LockError, DatasetError, BackendError, ObjectError, SceneError, StageError,
          TrainingError, ValueError)  # fmt: skip


def check_config(cfg: Config) -> None:
    """Values checked before any file is written (symjax.validate), and sim.timestep against
    the world's MJCF."""
    check_values(cfg)
    check_timestep(cfg, mujoco.MjModel.from_xml_path(str(MJCF_DIR / "scene.xml")).opt.timestep)


def _run(args, cfg: Config, **parts) -> Run:
    return Run.at(cfg, args.out, progress=not args.quiet, **parts)


def collect(args, cfg: Config) -> None:
    manifest = STAGES["collect"].run(_run(args, cfg, data=args.out))
    print(f"{manifest['rows']} interactions in {Path(args.out)} ({manifest['backend']} backend)")


def train(args, cfg: Config) -> None:
    run = _run(args, cfg, data=args.data, train=args.out, variants=args.variant, seeds=args.seeds)
    res = STAGES["train"].run(run)
    print(
        f"position-effect error on {res['test_rows']} held-out interactions (cm), "
        f"seeds {res['seeds']}:"
    )
    for v, r in res["effect_error_cm"].items():
        paper = EFFECT_ERROR_CM[v]
        print(
            f"  {v:<16} {r['mean']:.3f} +- {r['std']:.3f}   "
            f"(paper {paper[0]:.2f} +- {paper[1]:.3f})"
        )
    for v, p in res["effect_error_pvalues"].items():
        print(f"  paired t-test ours vs {v}: p = {p:.3g}")


def cnmp(args, cfg: Config) -> None:
    res = STAGES["cnmp"].run(_run(args, cfg, data=args.data, train=args.train_dir, plan=args.out))
    print(
        f"agent in {Path(args.out) / 'agent'}; CNMP on {res['rows']} held-out interactions: "
        f"joint error {res['trajectory_error_rad']:.4f} rad from the home pose; executed, the "
        f"object ends {res['physical_effect_error_cm']:.2f} cm (L1, mean over time) from the "
        "recorded effect"
    )


def baseline(args, cfg: Config) -> None:
    objs = tuple(args.task_objects or ())
    res = STAGES["baseline"].run(_run(args, cfg, data=args.data, baseline=args.out,
                                      baseline_objects=objs))  # fmt: skip
    method = METHODS[cfg.dp.obs]
    for obj, r in res["task1_error_cm"].items():
        if method in r:
            s = res["task2_success_pct"][obj][method]
            print(
                f"{obj:<12} {method}: task 1 {r[method]['mean']:6.2f} +- {r[method]['std']:.2f} cm"
                f"   task 2 {s['mean']:5.1f} +- {s['std']:.1f} %"
            )


def reproduce(args, cfg: Config) -> None:
    res = run_reproduce(cfg, args.out, cfg.collect.backend, args.stages, progress=not args.quiet)
    print(f"total {res.get('timing_s', {}).get('total', 0):.0f} s over all finished stages")


def _which_test(args, cfg: Config) -> tuple[int, int, int | None]:
    """(n, seed, test) for run_task: --seed S alone -> a one-test set of seed S; --test K
    [--run R] -> test K of the tasks stage's run R (n = plan.tests_per_object, seed = R, as
    run_tests draws them). Conflicting or out-of-range flags: a ValueError saying which."""
    if args.test is None:
        if args.run is not None:
            raise ValueError("--run R needs --test K (test K of run R of the tasks stage)")
        return 1, 0 if args.seed is None else args.seed, None
    if args.seed is not None:
        raise ValueError(
            "--seed and --test conflict: --test K [--run R] replays test K of the tasks stage's "
            "run R; --seed S plans a one-test set of its own"
        )
    n, runs, run = cfg.plan.tests_per_object, cfg.plan.runs, args.run or 0
    if not 0 <= args.test < n:
        raise ValueError(
            f"--test {args.test} is out of range: this agent's config runs tests 0 to {n - 1} "
            f"(plan.tests_per_object = {n})"
        )
    if not 0 <= run < runs:
        raise ValueError(
            f"--run {run} is out of range: this agent's config runs 0 to {runs - 1} "
            f"(plan.runs = {runs})"
        )
    return n, run, args.test


def _planned_test(args, cfg: Config):
    """(object, agent, run_task result) of the one test `plan` and `view` show: seeded on its own
    (--seed) or replayed from the tasks stage's set (--test, --run; see _which_test)."""
    n, seed, test = _which_test(args, cfg)  # flags checked before anything loads
    obj = resolve_object(args.object)  # unknown names fail before anything loads
    agent = load_agent(args.agent, cfg)
    z_o = object_symbol(agent.trained, args.object, cfg)
    res = run_task(cfg, args.task, args.object, z_o, agent.library, agent.controller, n,
                   seed=seed, backend=cfg.collect.backend, test=test)  # fmt: skip
    return obj, agent, res


def _score_line(args, obj, res) -> str:
    """The replayed test's score as the tasks stage records it in results.json's per_test."""
    key = f"per_test.task{args.task}.{obj.name}.ours[{args.run or 0}][{args.test}]"
    if args.task == 1:
        return f"{key} = {round(float(res['errors_cm'][0]), 3)} (Task 1 error, cm)"
    return f"{key} = {str(bool(res['success'][0])).lower()} (Task 2 stacked)"


def plan(args, cfg: Config) -> None:
    obj, agent, res = _planned_test(args, cfg)
    ep = res["episodes"][0]
    which = (
        f"test seed {0 if args.seed is None else args.seed}"
        if args.test is None
        else f"test {args.test} of run {args.run or 0} of the tasks stage"
    )
    print(
        f"{obj.name}: object symbol z_o={ep.z_o}; task {args.task} ({which}); "
        f"start {np.round(ep.positions[0], 3)}  goal {np.round(ep.goal, 3)}"
    )
    print("\n".join(episode_lines(ep, cfg.sim.T, agent.action_primitives)))
    print(f"{len(ep.executed)} steps, {ep.replans} replans; {outcome(cfg, res, 0)[1]}")
    if args.test is not None:
        print(_score_line(args, obj, res))


def render(args, cfg: Config) -> None:
    if gl_available() is None:
        print(no_gl_notice())
        return
    resolve_object(args.object)  # unknown names fail before anything loads
    agent = load_agent(args.agent, cfg)
    done = []

    def report(path, ok: bool, line: str) -> None:
        done.append(ok)
        print(f"{path}: {line}", flush=True)

    render_videos(
        cfg, agent, [args.object], [args.task], args.tests, args.out, args.seed, report=report
    )
    print(f"{sum(done)} of {len(done)} tests succeeded")


def view_test(args, cfg: Config) -> None:
    """The test `plan` runs, printed as `plan` prints it, then replayed in MuJoCo's viewer.
    Without a display: a ViewerError (exit 2) before anything loads, naming `symjax render`."""
    why = display_problem()
    if why is not None:
        raise ViewerError(
            f"{why}: the interactive viewer needs a display; `symjax render` (same flags) films "
            "the same test headless into OUT/videos/"
        )
    obj, agent, res = _planned_test(args, cfg)
    ep, tests = res["episodes"][0], res["tests"]
    print("\n".join(episode_lines(ep, cfg.sim.T, agent.action_primitives)))
    print(outcome(cfg, res, 0)[1])
    if args.test is not None:
        print(_score_line(args, obj, res))
    scene = build_scene(args.object, None if args.task == 1 else float(tests.target_height[0]))
    starts = ep.start_qpos or [
        scene.home_qpos(tests.start[0], None if args.task == 1 else tests.target_xy[0])
    ]
    print("replaying in the viewer; close its window to end", flush=True)
    dt = cfg.sim.n_sub * cfg.sim.timestep  # one control interval: real time
    view(scene, trajectory(scene, starts, ep.ctrls, cfg.sim.n_sub), dt, ep.goal)


def fewshot(args, cfg: Config) -> None:
    name = resolve_object(args.object).name  # unknown names fail before anything loads
    agent = load_agent(args.agent, cfg)
    res = categorise(cfg, agent, args.object, args.demos, args.seed, cfg.collect.backend)
    write_json(Path(args.out) / f"fewshot_{name}.json", res)
    seen = res["seen_object_symbols"]
    print(f"{name}: {args.demos} demonstrations, action symbols {res['demo_action_symbols']}")
    rule = res["match_rule"]
    for z, err in res["candidate_errors"].items():
        carriers = ", ".join(o for o, s in seen.items() if s == z) or "-"
        cm = res["candidate_position_errors_cm"][z]
        score = res["candidate_scores"][z]
        print(
            f"  z_o={z}: {rule} {score:.3f}, effect error {err:.3f} (position {cm:.2f} cm)  "
            f"seen: {carriers}"
        )
    if res["runner_up_symbol"] is not None:
        noise = res["match_margin_noise"]
        print(
            f"margin {res['match_margin']:.3f} over z_o={res['runner_up_symbol']} "
            f"(noise {'unknown' if noise is None else f'{noise:.3f}'})"
            + (": within noise, the symbol is a guess" if res["match_ambiguous"] else "")
        )
    print(
        f"effect symbol {res['effect_symbol']} (nearest seen: {res['nearest_seen_by_effect']}); "
        f"visual symbol {res['visual_symbol']} ("
        + (
            f"nearest seen: {res['nearest_seen_by_visual']}"
            if res["visual_symbol_carriers"]
            else f"no seen object carries it; closest look: {res['nearest_seen_by_visual']}"
        )
        + ")"
    )


def check_results(args, cfg: Config) -> int:
    if args.compare is not None:
        if args.results is not None or args.acts or args.partial:
            raise ValueError("--compare A B takes no RESULTS, --acts or --partial")
        lines, code = compare.main(*args.compare)
        print("\n".join(lines))
        return code
    if args.results is None:
        raise ValueError("give a results.json to check, or --compare A B")
    found = check.main(args.results, full=not args.partial, acts=args.acts)
    for line in found:
        print(f"results check: {line}", file=sys.stderr)
    print(f"{args.results}: {'ok' if not found else f'{len(found)} problem(s)'}")
    return 1 if found else 0


def bench(args, cfg: Config) -> None:
    res = run_bench(
        args.what, cfg, Path(args.out), machine=args.machine, batches=args.batches,
        backends=args.backends, dataset=not args.sweep_only, agent=args.agent, data=args.data,
        naive_tests=args.naive_tests, results=args.results, progress=not args.quiet,
        tests=args.tests, counts=args.counts,
    )  # fmt: skip
    print(res["markdown"])


COMMANDS: dict[str, Callable[[argparse.Namespace, Config], int | None]] = {
    "collect": collect,
    "train": train,
    "cnmp": cnmp,
    "plan": plan,
    "render": render,
    "view": view_test,
    "fewshot": fewshot,
    "baseline": baseline,
    "reproduce": reproduce,
    "check": check_results,
    "bench": bench,
}
