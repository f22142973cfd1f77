"""The `symjax` console script: thin argument handling over the stage functions."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from symjax.config import Config, get_config


def _errors() -> tuple[type[Exception], ...]:
    from symjax.data.dataset import DatasetError
    from symjax.lock import LockError
    from symjax.sim.backends import BackendError
    from symjax.sim.objects import ObjectError
    from symjax.sim.scene import SceneError
    from symjax.stages.reproduce import StageError
    from symjax.train.loop import TrainingError

    return (
        LockError,
        DatasetError,
        BackendError,
        ObjectError,
        SceneError,
        StageError,
        TrainingError,
        ValueError,
    )  # ConfigError, ObjectError, AgentError, TaskError are ValueErrors


AGENT_COMMANDS = ("plan", "render", "fewshot", "view")


def _agent_base(args: argparse.Namespace) -> Config | None:
    """For a command that loads an agent: the config its agent.json records (an agent folder
    says how it was made), with the physics backend and devices left to this machine. An
    explicit --preset other than the agent's is refused; None when the folder holds no
    readable agent (loading it then says why)."""
    import dataclasses

    from symjax.act.agent import AgentError, read_agent_config

    if args.command not in AGENT_COMMANDS:
        return None
    try:
        made = read_agent_config(args.agent)
    except AgentError:
        return None  # load_agent names the problem, after the usual checks
    if args.preset is not None and args.preset != made.preset:
        raise AgentError(
            f"{args.agent} was made with --preset {made.preset}; drop --preset or pass "
            f"--preset {made.preset}"
        )
    collect = dataclasses.replace(made.collect, backend="auto")
    return dataclasses.replace(made, collect=collect, devices=None)


def resolve_config(args: argparse.Namespace, overrides: list[str]) -> Config:
    """Preset (or the loaded agent's own config), then the common flags, then any
    `--section.field value` override (tyro)."""
    import dataclasses

    import tyro

    cfg = _agent_base(args)
    if cfg is None:
        cfg = get_config(args.preset or "quick")
    collect = cfg.collect
    if getattr(args, "backend", None):
        collect = dataclasses.replace(collect, backend=args.backend)
    if getattr(args, "objects", None):
        collect = dataclasses.replace(collect, objects=tuple(args.objects))
    cfg = dataclasses.replace(cfg, collect=collect)
    if getattr(args, "devices", None) is not None:
        cfg = dataclasses.replace(cfg, devices=args.devices)
    if overrides:
        cfg = tyro.cli(Config, default=cfg, args=overrides, prog=f"symjax {args.command}")
    return cfg


def _save_config(cfg: Config, out: Path, name: str = "config.json") -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / name).write_text(json.dumps(cfg.to_dict(), indent=1, sort_keys=True))


def cmd_collect(args, cfg: Config) -> None:
    from symjax.data.collect import collect

    out = Path(args.out)
    manifest = collect(cfg, out, progress=not args.quiet)
    print(f"{manifest['rows']} interactions in {out} ({manifest['backend']} backend)")


def cmd_train(args, cfg: Config) -> None:
    from symjax.stages.paper import EFFECT_ERROR_CM
    from symjax.stages.table1 import main

    res = main(
        cfg, args.data, args.out, variants=args.variant, seeds=args.seeds, progress=not args.quiet
    )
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


def _agent(args, cfg: Config):
    """The agent folder named by --agent, checked against the config of this call."""
    from symjax.act.agent import load_agent

    return load_agent(args.agent, cfg)


def cmd_cnmp(args, cfg: Config) -> None:
    from symjax.data.dataset import load_dataset
    from symjax.fingerprint import fingerprint, require
    from symjax.stages.cnmp import main
    from symjax.train.loop import train_variant

    ds = load_dataset(args.data)
    require(args.train_dir, fingerprint(cfg, ("model", "train"), ds.manifest))
    trained = train_variant(
        cfg, ds, "ours", Path(args.train_dir) / "ours", seeds=cfg.train.seeds, load_only=True
    )
    res, _ = main(cfg, ds, trained, args.out, cfg.collect.backend, progress=not args.quiet)
    print(
        f"agent in {Path(args.out) / 'agent'}; CNMP on {res['rows']} held-out interactions: "
        f"joint error {res['trajectory_error_rad']:.4f} rad from the home pose; executed, the "
        f"object ends {res['physical_effect_error_cm']:.2f} cm (L1, mean over time) from the "
        "recorded effect"
    )


def _planned_test(args, cfg: Config):
    """(object, agent, run_task result) of the one seeded test `plan` and `view` show."""
    from symjax.act.run_tasks import object_symbol, run_task
    from symjax.sim.objects import resolve_object

    obj = resolve_object(args.object)  # unknown names fail before anything loads
    agent = _agent(args, cfg)
    z_o = object_symbol(agent.trained, args.object, cfg)
    res = run_task(
        cfg,
        args.task,
        args.object,
        z_o,
        agent.library,
        agent.controller,
        1,
        seed=args.seed,
        backend=cfg.collect.backend,
    )
    return obj, agent, res


def cmd_plan(args, cfg: Config) -> None:
    from symjax.act.execute import episode_lines
    from symjax.act.run_tasks import outcome

    obj, agent, res = _planned_test(args, cfg)
    ep = res["episodes"][0]
    print(
        f"{obj.name}: object symbol z_o={ep.z_o}; task {args.task} (test seed {args.seed}); "
        f"start {np.round(ep.positions[0], 3)}  goal {np.round(ep.goal, 3)}"
    )
    print("\n".join(episode_lines(ep, cfg.sim.T, agent.action_primitives)))
    print(f"{len(ep.executed)} steps, {ep.replans} replans; {outcome(cfg, res, 0)[1]}")


def cmd_render(args, cfg: Config) -> None:
    from symjax.render import gl_available, no_gl_notice

    if gl_available() is None:  # before mujoco is imported, so MUJOCO_GL can still be chosen
        print(no_gl_notice())
        return
    from symjax.render import render_videos
    from symjax.sim.objects import resolve_object

    resolve_object(args.object)  # unknown names fail before anything loads
    agent = _agent(args, cfg)
    done = []

    def report(path, ok: bool, line: str) -> None:
        done.append(ok)
        print(f"{path}: {line}", flush=True)

    render_videos(
        cfg, agent, [args.object], [args.task], args.tests, args.out, args.seed, report=report
    )
    print(f"{sum(done)} of {len(done)} tests succeeded")


def cmd_view(args, cfg: Config) -> None:
    """The test `plan` runs, printed as `plan` prints it, then replayed in MuJoCo's viewer.
    Without a display: a ViewerError (exit 2) before anything loads, naming `symjax render`."""
    from symjax.viewer import ViewerError, display_problem

    why = display_problem()
    if why is not None:
        raise ViewerError(
            f"{why}: the interactive viewer needs a display; `symjax render` (same flags) films "
            "the same test headless into OUT/videos/"
        )
    from symjax.act.execute import episode_lines
    from symjax.act.run_tasks import outcome
    from symjax.sim.scene import build_scene
    from symjax.viewer import trajectory, view

    obj, agent, res = _planned_test(args, cfg)
    ep, tests = res["episodes"][0], res["tests"]
    print("\n".join(episode_lines(ep, cfg.sim.T, agent.action_primitives)))
    print(outcome(cfg, res, 0)[1])
    scene = build_scene(args.object, None if args.task == 1 else float(tests.target_height[0]))
    starts = ep.start_qpos or [
        scene.home_qpos(tests.start[0], None if args.task == 1 else tests.target_xy[0])
    ]
    print("replaying in the viewer; close its window to end", flush=True)
    dt = cfg.sim.n_sub * cfg.sim.timestep  # one control interval: real time
    view(scene, trajectory(scene, starts, ep.ctrls, cfg.sim.n_sub), dt, ep.goal)


def cmd_fewshot(args, cfg: Config) -> None:
    from symjax.fewshot import categorise
    from symjax.sim.objects import resolve_object

    name = resolve_object(args.object).name  # unknown names fail before anything loads
    agent = _agent(args, cfg)
    res = categorise(cfg, agent, args.object, args.demos, args.seed, cfg.collect.backend)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"fewshot_{name}.json").write_text(json.dumps(res, indent=1, sort_keys=True))
    seen = res["seen_object_symbols"]
    print(f"{name}: {args.demos} demonstrations, action symbols {res['demo_action_symbols']}")
    for z, err in res["candidate_errors"].items():
        carriers = ", ".join(o for o, s in seen.items() if s == z) or "-"
        cm = res["candidate_position_errors_cm"][z]
        print(f"  z_o={z}: effect error {err:.3f} (position {cm:.2f} cm)  seen: {carriers}")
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


def cmd_baseline(args, cfg: Config) -> None:
    from symjax.stages.baseline import METHOD, main

    res = main(
        cfg, args.data, args.out, args.task_objects, cfg.collect.backend, progress=not args.quiet
    )
    for obj, r in res["task1_error_cm"].items():
        if METHOD in r:
            s = res["task2_success_pct"][obj][METHOD]
            print(
                f"{obj:<12} {METHOD}: task 1 {r[METHOD]['mean']:6.2f} +- {r[METHOD]['std']:.2f} cm"
                f"   task 2 {s['mean']:5.1f} +- {s['std']:.1f} %"
            )


def cmd_reproduce(args, cfg: Config) -> None:
    from symjax.stages.reproduce import reproduce

    res = reproduce(cfg, args.out, cfg.collect.backend, args.stages, progress=not args.quiet)
    print(f"total {res.get('timing_s', {}).get('total', 0):.0f} s over all finished stages")


def cmd_check(args, cfg: Config) -> int:
    from symjax.stages.check import main as check

    found = check(args.results, full=not args.partial, acts=args.acts)
    for line in found:
        print(f"results check: {line}", file=sys.stderr)
    print(f"{args.results}: {'ok' if not found else f'{len(found)} problem(s)'}")
    return 1 if found else 0


def cmd_bench(args, cfg: Config) -> None:
    from symjax.bench import run_bench

    res = run_bench(
        args.what,
        cfg,
        Path(args.out),
        machine=args.machine,
        batches=args.batches,
        backends=args.backends,
        dataset=not args.sweep_only,
        agent=args.agent,
        data=args.data,
        naive_tests=args.naive_tests,
        results=args.results,
        progress=not args.quiet,
    )
    print(res["markdown"])


def build_parser(preset: str = "quick") -> argparse.ArgumentParser:
    """The console script's parser; `preset` gives the defaults its help lists."""
    from symjax.cli_help import overrides_help

    helptext = overrides_help(get_config(preset))

    p = argparse.ArgumentParser(
        prog="symjax",
        description="Object and action symbols from effect prediction (JAX/MJX). "
        "Any config field can "
        "be overridden after the flags, e.g. --collect.per-object 50 --sim.T 40.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp, out_default):
        sp.formatter_class = argparse.RawDescriptionHelpFormatter
        sp.epilog = "\n\n".join(x for x in (sp.epilog, helptext) if x)
        sp.add_argument(
            "--preset",
            default=None,
            choices=["debug", "quick", "paper"],
            help="debug: seconds, for tests; quick (default): a CPU; paper: the paper's, a GPU. "
            "A command given --agent takes the agent's own preset and config",
        )
        sp.add_argument(
            "--out",
            default=None,
            help=f"output directory (default: {out_default.format(preset='<preset>')})",
        )
        sp.set_defaults(out_template=out_default)
        sp.add_argument(
            "--backend",
            choices=["auto", "cpu", "mjx", "mjx-warp"],
            default=None,
            help="physics: cpu = C MuJoCo (mujoco.rollout), mjx = MJX on JAX, mjx-warp = MJX on "
            "Warp; auto (default): mjx when JAX sees a GPU, else cpu",
        )
        sp.add_argument("--quiet", action="store_true", help="no progress bar")

    def devices_flag(sp):  # noqa: E306
        sp.add_argument(
            "--devices",
            type=int,
            default=None,
            help="JAX devices to split batches over (default: all visible; "
            "the cpu physics backend ignores it)",
        )

    c = sub.add_parser("collect", help="random exploration -> dataset shards (resumable)")
    common(c, "data/{preset}")
    c.add_argument(
        "--objects", nargs="+", help="object names or MJCF paths (default: the five seen)"
    )
    devices_flag(c)
    c.set_defaults(func=cmd_collect)

    t = sub.add_parser("train", help="effect network: variants x seeds, Table I (resumable)")
    common(t, "runs/{preset}/train")
    t.add_argument("--data", required=True, help="dataset directory from `symjax collect`")
    t.add_argument(
        "--variant",
        nargs="+",
        choices=["ours", "single_stage", "fully_connected"],
        default=None,
        help="default: all three",
    )
    t.add_argument("--seeds", type=int, nargs="+", default=None)
    devices_flag(t)
    t.set_defaults(func=cmd_train)

    cn = sub.add_parser("cnmp", help="build the agent (library + CNMP) of a finished train run")
    common(cn, "runs/{preset}/plan")
    cn.add_argument("--data", required=True, help="the dataset the train run was trained on")
    cn.add_argument("--train-dir", required=True, help="a finished `symjax train` output")
    cn.set_defaults(func=cmd_cnmp)

    agent_help = "an agent folder (OUT/agent of `symjax cnmp`, or a run's plan/agent)"
    pl = sub.add_parser("plan", help="plan and execute one Task 1 / Task 2 test with an agent")
    common(pl, "runs/{preset}/plan")
    pl.add_argument("--agent", required=True, help=agent_help)
    pl.add_argument("--task", type=int, choices=[1, 2], default=1)
    pl.add_argument("--object", default="cube", help="object name or MJCF path")
    pl.add_argument("--seed", type=int, default=0, help="which seeded test")
    pl.set_defaults(func=cmd_plan)

    r = sub.add_parser("render", help="videos of an agent's planned executions -> OUT/videos/")
    common(r, "runs/{preset}/plan")
    r.add_argument("--agent", required=True, help=agent_help)
    r.add_argument("--task", type=int, choices=[1, 2], default=1)
    r.add_argument("--object", default="cube", help="object name or MJCF path")
    r.add_argument("--tests", type=int, default=2, help="how many seeded tests to film")
    r.add_argument("--seed", type=int, default=0, help="the first test's seed")
    r.set_defaults(func=cmd_render)

    vw = sub.add_parser(
        "view",
        help="replay one planned test in MuJoCo's interactive viewer (needs a display)",
        description="Plans and executes the test `symjax plan` does, prints it, then replays it "
        "in MuJoCo's viewer until its window is closed. Without a display (no DISPLAY or "
        "WAYLAND_DISPLAY, or MUJOCO_GL=egl|osmesa) it says so in one line and exits 2: "
        "`symjax render` films the same test headless.",
    )
    common(vw, "runs/{preset}/plan")
    vw.add_argument("--agent", required=True, help=agent_help)
    vw.add_argument("--task", type=int, choices=[1, 2], default=1)
    vw.add_argument("--object", default="cube", help="object name or MJCF path")
    vw.add_argument("--seed", type=int, default=0, help="which seeded test")
    vw.set_defaults(func=cmd_view)

    fs = sub.add_parser("fewshot", help="object symbol of a novel object from a few demos")
    common(fs, "runs/{preset}/plan")
    fs.add_argument("--agent", required=True, help=agent_help)
    fs.add_argument("--object", required=True, help="object name or MJCF path")
    fs.add_argument("--demos", type=int, default=3, help="demonstrations (the paper: 3)")
    fs.add_argument("--seed", type=int, default=0, help="seed of the demonstrations")
    fs.set_defaults(func=cmd_fewshot)

    bl = sub.add_parser("baseline", help="train a baseline, run Task 1 / 2 with it (resumable)")
    common(bl, "runs/{preset}/baseline")
    bl.add_argument("method", choices=["dp"], help="dp: Diffusion Policy (Chi et al. 2023)")
    bl.add_argument("--data", required=True, help="dataset directory from `symjax collect`")
    bl.add_argument(
        "--objects",
        nargs="+",
        dest="task_objects",
        default=None,
        help="object names or MJCF paths, besides the preset's plan.task_objects",
    )
    bl.set_defaults(func=cmd_baseline)

    from symjax.stages.reproduce import STAGES

    rp = sub.add_parser(
        "reproduce",
        help="every stage end to end (resumable) -> results.json, report.md",
        description="Runs the stages in order into --out, skipping those stages.json marks done; "
        "a folder made with another config is refused. The report is rebuilt after every call.",
        epilog=f"stages, in order: {', '.join(STAGES)}",
    )
    common(rp, "runs/{preset}")
    rp.add_argument(
        "--stages",
        nargs="+",
        default=None,
        metavar="STAGE",
        help="run only these stages (default: all, in order; listed below)",
    )
    rp.set_defaults(func=cmd_reproduce)

    ck = sub.add_parser("check", help="check a reproduce run's results.json (exit 1 on problems)")
    ck.add_argument("results", help="path of a results.json written by `symjax reproduce`")
    ck.add_argument("--acts", action="store_true", help="also check that its agent reaches goals")
    ck.add_argument("--partial", action="store_true", help="not every stage ran: no missing keys")
    ck.set_defaults(func=cmd_check, preset="quick", out=None, out_template=None, quiet=True)

    b = sub.add_parser("bench", help="measure speed on this machine -> runs/bench/<machine>.json")
    common(b, "runs/bench")  # never over the committed results/bench
    b.add_argument("what", choices=["collect", "train", "plan", "all"])
    b.add_argument("--machine", default=None, help="name for the JSON file (default: derived)")
    b.add_argument("--batches", type=int, nargs="+", default=None)
    b.add_argument("--backends", nargs="+", default=None, choices=["cpu", "mjx", "mjx-warp"])
    b.add_argument("--sweep-only", action="store_true", help="skip timing the preset's dataset")
    b.add_argument("--agent", default=None, help="plan: dir with library.npz (default: trained)")
    b.add_argument("--data", default=None, help="plan: dataset to train a missing agent on")
    b.add_argument("--naive-tests", type=int, default=30, help="plan: tests for the naive A*")
    b.add_argument("--results", default=None, help="all: a results.json whose timing_s to add")
    b.set_defaults(func=cmd_bench)
    return p


def use_compilation_cache() -> str | None:
    """Keeps XLA's compiled programs on disk (JAX's persistent cache), so a second run on the same
    machine skips the compiles: an MJX rollout's first call on the 2-core CPU drops from 32 s to
    8 s (tracing is what remains). SYMJAX_XLA_CACHE names the folder; "off" switches it off;
    a JAX_COMPILATION_CACHE_DIR set by the user wins. Returns the folder used."""
    import os

    where = os.environ.get("SYMJAX_XLA_CACHE", "")
    if where == "off":
        return None
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    where = where or os.path.join(base, "symjax", "xla")
    import jax

    jax.config.update("jax_compilation_cache_dir", where)
    return where


def check_config(cfg: Config) -> None:
    """Values checked before any file is written (symjax.validate), and sim.timestep against
    the world's MJCF."""
    import mujoco

    from symjax.sim.objects import MJCF_DIR
    from symjax.validate import check_timestep, check_values

    check_values(cfg)
    check_timestep(cfg, mujoco.MjModel.from_xml_path(str(MJCF_DIR / "scene.xml")).opt.timestep)


def _lock(args):
    """The output folder's lock for commands that write into one (symjax.lock)."""
    import contextlib

    from symjax.lock import hold

    if args.command in ("check", "bench") or not getattr(args, "out", None):
        return contextlib.nullcontext()
    return hold(args.out)


def _preset_named(argv: list[str]) -> str:
    """The --preset of a command line, before parsing (so that --help shows its defaults)."""
    for i, a in enumerate(argv):
        if a.startswith("--preset="):
            return a.split("=", 1)[1] if a.split("=", 1)[1] in ("debug", "paper") else "quick"
        if a == "--preset" and i + 1 < len(argv) and argv[i + 1] in ("debug", "paper"):
            return argv[i + 1]
    return "quick"


def main(argv: list[str] | None = None) -> int:
    use_compilation_cache()
    parser = build_parser(_preset_named(sys.argv[1:] if argv is None else argv))
    args, overrides = parser.parse_known_args(argv)
    bad = [o for o in overrides if o.startswith("--") and "." not in o.split("=")[0]]
    if bad:
        parser.error(f"unrecognised arguments: {' '.join(bad)}")
    try:
        cfg = resolve_config(args, overrides)
        if args.out is None and args.out_template is not None:
            args.out = args.out_template.format(preset=cfg.preset)
        if args.command != "check":
            check_config(cfg)
        with _lock(args):
            code = args.func(args, cfg)
            if args.command not in ("bench", "reproduce", "check"):  # reproduce writes its own
                _save_config(cfg, Path(args.out), "config.json")
    except _errors() as exc:
        print(f"symjax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system: permissions, a full disk, a missing folder
        where = f": {exc.filename}" if exc.filename else ""
        print(f"symjax {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: one line, the traceback on request
        import os

        if os.environ.get("SYMJAX_TRACEBACK"):
            raise
        print(
            f"symjax {args.command}: internal error: {type(exc).__name__}: {exc} "
            "(SYMJAX_TRACEBACK=1 prints where)",
            file=sys.stderr,
        )
        return 3
    except KeyboardInterrupt:
        print(
            f"symjax {args.command}: interrupted; run the same command again to resume",
            file=sys.stderr,
        )
        return 130
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
