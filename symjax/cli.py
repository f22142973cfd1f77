"""The `symjax` console script: parse, resolve the config, hold the output's lock, run."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import sys
from pathlib import Path

import tyro

from symjax.act.agent_meta import AgentError, read_agent_config
from symjax.cli_args import build_parser
from symjax.config import PRESETS, Config, differences, get_config
from symjax.failures import (
    Interrupted,
    environment_problem,
    exit_code,
    file_system_error,
    finished,
    held_back,
    one_line,
    raise_on_signals,
    restore_signals,
)
from symjax.fingerprint import field_at
from symjax.io import write_json
from symjax.lock import hold
from symjax.validate import check_values

__all__ = ["build_parser", "main", "resolve_config"]


AGENT_COMMANDS = ("plan", "render", "fewshot", "view")


def _agent_base(args: argparse.Namespace) -> Config | None:
    """For a command that loads an agent: the config its agent.json records (an agent folder
    says how it was made), with the physics backend and devices left to this machine. An
    explicit --preset other than the agent's is refused; None when the folder holds no
    readable agent (loading it then says why)."""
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


# what an agent is built of (its networks, library and dataset) and what no agent command reads:
# a flag there cannot take effect on a loaded agent
_BAKED = ("sim.", "model.", "train.", "cnmp.", "collect.", "plan.support_threshold")
_UNREAD = ("dp.", "ceiling.")


def _refuse_baked(args: argparse.Namespace, made: Config, cfg: Config) -> None:
    """AgentError naming the first flag that changes a field of _BAKED or _UNREAD from what the
    loaded agent's config holds."""
    old, new = made.to_dict(), cfg.to_dict()
    for field in differences(old, new):
        if field == "collect.backend" or not field.startswith(_BAKED + _UNREAD):
            continue
        flag = "--" + field.replace("_", "-")
        if field.startswith(_UNREAD):
            raise AgentError(f"{flag}: symjax {args.command} does not read {field}; drop it")
        raise AgentError(
            f"{flag} cannot take effect on a loaded agent: {args.agent} was built with {field} = "
            f"{field_at(old, field)!r}; drop the flag, or build an agent with it (symjax train "
            "and symjax cnmp)"
        )


def resolve_config(args: argparse.Namespace, overrides: list[str]) -> Config:
    """Preset (or the loaded agent's own config), then the common flags, then any
    `--section.field value` override (tyro); for an agent, no flag that cannot take effect."""
    made = _agent_base(args)
    cfg = made if made is not None else get_config(args.preset or "quick")
    collect = cfg.collect
    if getattr(args, "backend", None):
        collect = dataclasses.replace(collect, backend=args.backend)
    if getattr(args, "objects", None):
        collect = dataclasses.replace(collect, objects=tuple(args.objects))
    cfg = dataclasses.replace(cfg, collect=collect)
    if getattr(args, "devices", None) is not None:
        cfg = dataclasses.replace(cfg, devices=args.devices)
    if overrides:
        cfg = _parse_overrides(cfg, overrides, f"symjax {args.command}")
    if made is not None:
        _refuse_baked(args, made, cfg)
    return cfg


def _parse_overrides(cfg: Config, overrides: list[str], prog: str) -> Config:
    """cfg with the `--section.field value` overrides (tyro; a bool takes True or False, as the
    help says); a value tyro refuses is a ValueError of one line, not tyro's boxed message."""
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said), contextlib.redirect_stdout(said):
            return tyro.cli(
                Config, default=cfg, args=overrides, prog=prog,
                config=(tyro.conf.FlagConversionOff,),
            )  # fmt: skip
    except SystemExit:
        raise ValueError(
            _tyro_message(said.getvalue()) or "could not parse " + " ".join(overrides)
        ) from None


def _tyro_message(text: str) -> str:
    """One line from tyro's boxed error: the box's message, and the option it suggests."""
    blocks: list[list[str]] = [[]]
    for ln in text.splitlines():
        ln = ln.strip(" │╭╰╮╯")
        if ln and set(ln) <= set("-─ "):  # a rule between the box's parts
            blocks.append([])
        elif ln:
            blocks[-1].append(ln)
    if len(blocks) < 2 or not blocks[1]:
        return ""
    msg = " ".join(blocks[1])
    hint = [b for b in blocks[2:] if b and b[0].startswith("Perhaps you meant")]
    if hint and len(hint[0]) > 1:
        msg += f" (perhaps {hint[0][1].split()[0]})"
    return msg


def _lock(args):
    """The output folder's lock for commands that write into one (symjax.lock)."""
    if args.command in ("check", "bench") or not getattr(args, "out", None):
        return contextlib.nullcontext()
    return hold(args.out)


def _preset_named(argv: list[str]) -> str:
    """The --preset of a command line, before parsing (so that --help shows its defaults)."""
    for i, a in enumerate(argv):
        name = a.split("=", 1)[1] if a.startswith("--preset=") else None
        if a == "--preset" and i + 1 < len(argv):
            name = argv[i + 1]
        if name in PRESETS:
            return name
    return "quick"


def _run(args: argparse.Namespace, cfg: Config, commands) -> int:
    if args.out is None and args.out_template is not None:
        args.out = args.out_template.format(preset=cfg.preset)
    if args.command != "check":
        commands.check_config(cfg)
    with _lock(args):
        code = commands.COMMANDS[args.command](args, cfg)
        if args.command not in ("bench", "reproduce", "check"):  # reproduce writes its own
            write_json(Path(args.out) / "config.json", cfg.to_dict())
    return code or 0


def _say(args: argparse.Namespace | None, kind: str, text: str) -> None:
    command = f"symjax {args.command}" if args is not None else "symjax"
    print(f"{command}: {kind}: {text}", file=sys.stderr)


def _failure(args: argparse.Namespace, exc: Exception) -> int:
    """The one line and exit status of a command that raised: 2 for the file system and for the
    errors a user can fix (the commands' ERRORS), 3 for a bug."""
    fs = file_system_error(exc)
    commands = sys.modules.get("symjax.cli_commands")
    if fs is not None or isinstance(exc, commands.ERRORS if commands else ValueError):
        _say(args, "error", fs or one_line(exc))
        return 2
    if isinstance(exc, OSError):  # the file system, an errno the line above does not know
        where = f": {exc.filename}" if exc.filename else ""
        _say(args, "error", f"{exc.strerror or one_line(exc)}{where}")
        return 2
    _say(args, "internal error", f"{type(exc).__name__}: {one_line(exc)} "
         "(SYMJAX_TRACEBACK=1 prints where)")  # fmt: skip
    return 3


def _main(argv: list[str] | None, seen: list) -> int:
    parser = build_parser(_preset_named(sys.argv[1:] if argv is None else argv))
    args, overrides = parser.parse_known_args(argv)
    seen.append(args)
    bad = [o for o in overrides if o.startswith("--") and "." not in o.split("=")[0]]
    if bad:
        parser.error(f"unrecognised arguments: {' '.join(bad)}")
    try:  # a refused value needs no JAX: checked before the commands load
        cfg = resolve_config(args, overrides)
        if args.command != "check":
            check_values(cfg)
    except (AgentError, ValueError) as exc:
        _say(args, "error", one_line(exc))
        return 2
    problem = environment_problem()  # before the imports that would fail on it
    if problem is not None:
        _say(args, "error", problem)
        return 2
    try:
        # lazy: the commands import every stage (JAX, Flax, MuJoCo), which --help and a refused
        # flag need not wait for
        from symjax import cli_commands as commands
        from symjax.sharding import use_compilation_cache

        use_compilation_cache()
        with held_back():
            return _run(args, cfg, commands)
    except Exception as exc:  # one line; a bug's traceback on request
        if os.environ.get("SYMJAX_TRACEBACK"):
            raise
        return _failure(args, exc)


def main(argv: list[str] | None = None) -> int:
    """Run one command; exit 0, 1 (check found problems), 2 (an error the user can fix), 3 (a
    bug), 130 / 143 (SIGINT / SIGTERM) with one line saying what is done (docs/errors.md)."""
    old = raise_on_signals()
    seen: list = []  # the parsed flags, once parsed: the interrupt's line names their --out
    try:
        return _main(argv, seen)
    except KeyboardInterrupt as exc:
        args = seen[0] if seen else None
        how = f"interrupted ({exc})" if isinstance(exc, Interrupted) else "interrupted (SIGINT)"
        _say(args, how, finished(getattr(args, "command", None), getattr(args, "out", None)))
        return exit_code(exc)
    finally:
        restore_signals(old, exiting=argv is None)  # argv None: the console script


if __name__ == "__main__":
    sys.exit(main())
