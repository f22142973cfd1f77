"""The `symjax` console script: parse, resolve the config, hold the output's lock, run."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
from pathlib import Path

import tyro

from symjax.act.agent_meta import AgentError, read_agent_config
from symjax.cli_args import build_parser
from symjax.config import PRESETS, Config, get_config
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


def resolve_config(args: argparse.Namespace, overrides: list[str]) -> Config:
    """Preset (or the loaded agent's own config), then the common flags, then any
    `--section.field value` override (tyro)."""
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(_preset_named(sys.argv[1:] if argv is None else argv))
    args, overrides = parser.parse_known_args(argv)
    bad = [o for o in overrides if o.startswith("--") and "." not in o.split("=")[0]]
    if bad:
        parser.error(f"unrecognised arguments: {' '.join(bad)}")
    try:  # a refused value needs no JAX: checked before the commands load
        cfg = resolve_config(args, overrides)
        if args.command != "check":
            check_values(cfg)
    except (AgentError, ValueError) as exc:
        print(f"symjax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    # lazy: the commands import every stage (JAX, Flax, MuJoCo), which --help and a refused flag
    # need not wait for
    from symjax import cli_commands as commands
    from symjax.sharding import use_compilation_cache

    use_compilation_cache()
    try:
        return _run(args, cfg, commands)
    except commands.ERRORS as exc:
        print(f"symjax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system: permissions, a full disk, a missing folder
        where = f": {exc.filename}" if exc.filename else ""
        print(f"symjax {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: one line, the traceback on request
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


if __name__ == "__main__":
    sys.exit(main())
