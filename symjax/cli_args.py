"""The console script's commands and flags as tables, and the parser built from them."""

from __future__ import annotations

import argparse

from symjax.cli_help import overrides_help
from symjax.config import PRESETS, get_config
from symjax.stages import ORDER

Flag = tuple[tuple[str, ...], dict]

PRESET_HELP = (
    "debug: seconds, for tests; quick (default): a CPU; paper: the paper's, a GPU. "
    "A command given --agent takes the agent's own preset and config"
)
BACKEND_HELP = (
    "physics: cpu = C MuJoCo (mujoco.rollout), mjx = MJX on JAX, mjx-warp = MJX on Warp; "
    "auto (default): mjx when JAX sees a GPU, else cpu"
)
DEVICES: Flag = (("--devices",), dict(type=int, default=None, help="JAX devices to split batches "
                 "over (default: all visible; the cpu physics backend ignores it)"))  # fmt: skip
AGENT: Flag = (("--agent",), dict(required=True, help="an agent folder (OUT/agent of "
               "`symjax cnmp`, or a run's plan/agent)"))  # fmt: skip
TASK: Flag = (("--task",), dict(type=int, choices=[1, 2], default=1))
OBJECT: Flag = (("--object",), dict(default="cube", help="object name or MJCF path"))
SEED: Flag = (("--seed",), dict(type=int, default=None, help="which seeded test (default 0): a "
              "one-test set of its own, not test N of a stage's (see --test)"))  # fmt: skip
TEST: Flag = (("--test",), dict(type=int, default=None, metavar="K", help="replay test K of the "
              "tasks stage's run (see --run): the row whose score results.json's per_test "
              "holds"))  # fmt: skip
RUN: Flag = (("--run",), dict(type=int, default=None, metavar="R", help="with --test: the run "
             "(default 0; the stage's seed R of plan.runs)"))  # fmt: skip
DATA: Flag = (("--data",), dict(required=True, help="dataset directory from `symjax collect`"))
VIEW_TEXT = (
    "Plans and executes the test `symjax plan` does, prints it, then replays it in MuJoCo's "
    "viewer until its window is closed. Without a display (no DISPLAY or WAYLAND_DISPLAY, or "
    "MUJOCO_GL=egl|osmesa) it says so in one line and exits 2: `symjax render` films the same "
    "test headless."
)
CHECK_TEXT = (
    "symjax check RESULTS checks one results.json for its schema and value ranges. "
    "symjax check --compare A B compares two (e.g. of two machines): one line per number "
    "(name, A, B, verdict); a number differs when the 95 % intervals of A and B do not overlap "
    "(docs/architecture.md, 'Comparing two runs')."
)
REPRODUCE_TEXT = (
    "Runs the stages in order into --out, skipping those stages.json marks done; a folder made "
    "with another config is refused. The report is rebuilt after every call."
)

# name, help, default --out (None: no common flags), flags, further add_parser arguments
COMMANDS: list[tuple[str, str, str | None, list[Flag], dict]] = [
    ("collect", "random exploration -> dataset shards (resumable)", "data/{preset}", [
        (("--objects",), dict(nargs="+", help="object names or MJCF paths (default: the five "
                              "seen)")),
        DEVICES,
    ], {}),
    ("train", "effect network: variants x seeds, Table I (resumable)", "runs/{preset}/train", [
        DATA,
        (("--variant",), dict(nargs="+", choices=["ours", "single_stage", "fully_connected"],
                              default=None, help="default: all three")),
        (("--seeds",), dict(type=int, nargs="+", default=None)),
        DEVICES,
    ], {}),
    ("cnmp", "build the agent (library + CNMP) of a finished train run", "runs/{preset}/plan", [
        (("--data",), dict(required=True, help="the dataset the train run was trained on")),
        (("--train-dir",), dict(required=True, help="a finished `symjax train` output")),
    ], {}),
    ("plan", "plan and execute one Task 1 / Task 2 test with an agent", "runs/{preset}/plan",
     [AGENT, TASK, OBJECT, SEED, TEST, RUN], {}),
    ("render", "videos of an agent's planned executions -> OUT/videos/", "runs/{preset}/plan", [
        AGENT, TASK, OBJECT,
        (("--tests",), dict(type=int, default=2, help="how many seeded tests to film")),
        (("--seed",), dict(type=int, default=0, help="the first test's seed")),
    ], {}),
    ("view", "replay one planned test in MuJoCo's interactive viewer (needs a display)",
     "runs/{preset}/plan", [AGENT, TASK, OBJECT, SEED, TEST, RUN], dict(description=VIEW_TEXT)),
    ("fewshot", "object symbol of a novel object from a few demos", "runs/{preset}/plan", [
        AGENT,
        (("--object",), dict(required=True, help="object name or MJCF path")),
        (("--demos",), dict(type=int, default=3, help="demonstrations (the paper: 3)")),
        (("--seed",), dict(type=int, default=0, help="seed of the demonstrations")),
    ], {}),
    ("baseline", "train a baseline, run Task 1 / 2 with it (resumable)", "runs/{preset}/baseline", [
        (("method",), dict(choices=["dp"], help="dp: Diffusion Policy (Chi et al. 2023)")),
        DATA,
        (("--objects",), dict(nargs="+", dest="task_objects", default=None, help="object names "
                              "or MJCF paths, besides the preset's plan.task_objects")),
    ], {}),
    ("reproduce", "every stage end to end (resumable) -> results.json, report.md", "runs/{preset}",
     [(("--stages",), dict(nargs="+", default=None, metavar="STAGE", help="run only these "
                           "stages (default: all, in order; listed below)"))],
     dict(description=REPRODUCE_TEXT, epilog=f"stages, in order: {', '.join(ORDER)}")),
    ("check", "check a reproduce run's results.json, or compare two (exit 1 on problems)", None, [
        (("results",), dict(nargs="?", default=None, help="path of a results.json written by "
                            "`symjax reproduce`")),
        (("--acts",), dict(action="store_true", help="also check that its agent reaches goals")),
        (("--partial",), dict(action="store_true", help="not every stage ran: no missing keys")),
        (("--compare",), dict(nargs=2, metavar=("A", "B"), default=None, help="instead: list the "
                              "numbers of two results.json of one preset that differ beyond "
                              "their 95 %% intervals (exit 1 when some do)")),
    ], dict(description=CHECK_TEXT)),
    # runs/bench, never over the committed results/bench
    ("bench", "measure speed on this machine -> runs/bench/<machine>.json (eval: eval.json, "
     "stages: stages_<counts>.json)",
     "runs/bench", [
        (("what",), dict(choices=["collect", "train", "plan", "eval", "stages", "all"],
                         help="eval: episodes/s of the tasks stage, per-scene against stage "
                         "batching; stages: the tasks, oracle and fewshot stages' time on an "
                         "agent under --counts' tests")),
        (("--machine",), dict(default=None, help="name for the JSON file (default: derived)")),
        (("--batches",), dict(type=int, nargs="+", default=None)),
        (("--backends",), dict(nargs="+", default=None, choices=["cpu", "mjx", "mjx-warp"])),
        (("--sweep-only",), dict(action="store_true", help="skip timing the preset's dataset")),
        (("--agent",), dict(default=None, help="plan: dir with library.npz (default: trained); "
                            "eval: agent folder (default: results/quick/plan/agent)")),
        (("--tests",), dict(type=int, default=None, help="eval: tests per object and task "
                            "(default: the agent's config)")),
        (("--data",), dict(default=None, help="plan: dataset to train a missing agent on; "
                           "stages: the agent's dataset (the oracle rows)")),
        (("--counts",), dict(default="paper", choices=["debug", "quick", "paper"],
                             help="stages: the preset whose tests, runs and ceiling to run")),
        (("--naive-tests",), dict(type=int, default=30, help="plan: tests for the naive A*")),
        (("--results",), dict(default=None, help="all: a results.json whose timing_s to add")),
    ], {}),
]  # fmt: skip


def _common(sp: argparse.ArgumentParser, out_default: str, helptext: str) -> None:
    sp.formatter_class = argparse.RawDescriptionHelpFormatter
    sp.epilog = "\n\n".join(x for x in (sp.epilog, helptext) if x)
    sp.add_argument("--preset", default=None, choices=list(PRESETS), help=PRESET_HELP)
    where = out_default.format(preset="<preset>")
    sp.add_argument("--out", default=None, help=f"output directory (default: {where})")
    sp.set_defaults(out_template=out_default)
    sp.add_argument("--backend", choices=["auto", "cpu", "mjx", "mjx-warp"], default=None,
                    help=BACKEND_HELP)  # fmt: skip
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser(preset: str = "quick") -> argparse.ArgumentParser:
    """The console script's parser; `preset` gives the defaults its help lists."""
    helptext = overrides_help(get_config(preset))
    p = argparse.ArgumentParser(
        prog="symjax",
        description="Object and action symbols from effect prediction (JAX/MJX). Any config "
        "field can be overridden after the flags, e.g. --collect.per-object 50 --sim.T 40.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    for name, help_, out_default, flags, extra in COMMANDS:
        sp = sub.add_parser(name, help=help_, **extra)
        if out_default is None:  # check reads one file: no preset, output or progress
            sp.set_defaults(preset="quick", out=None, out_template=None, quiet=True)
        else:
            _common(sp, out_default, helptext)
        for names, kwargs in flags:
            sp.add_argument(*names, **kwargs)
    return p
