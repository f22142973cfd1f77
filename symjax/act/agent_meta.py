"""An agent folder's agent.json read without loading its networks (no JAX, no Flax): what the CLI
reads to pick the agent's config before it parses a command line (symjax.act.agent loads the
rest)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from symjax.config import Config, from_dict
from symjax.io import DamagedFile, read_json, sha256

AGENT_FORMAT = 1
REBUILD = "rebuild the agent with the cnmp stage (symjax cnmp)"
# the files of an agent folder that agent.json records the sha256 of: always, or when the agent
# has them (a decoder spread, stored non-Param state)
REQUIRED_FILES = ("library.npz", "effect_net.npz", "cnmp.npz")
OPTIONAL_FILES = ("effect_spread.npz", "effect_state.npz", "cnmp_state.npz")
KEYS = ("config", "variant", "seed", "seen_symbols", "effect_norm", "cnmp_norm", "files", "sha256")


class AgentError(ValueError):
    """An agent folder that is missing, damaged or made under another config."""


def _digest(meta: dict) -> str:
    """sha256 of agent.json's content but its own "sha256" (canonical JSON)."""
    rest = {k: v for k, v in meta.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def seal(meta: dict, folder: str | Path) -> dict:
    """meta with the sha256 of each agent file the folder holds ("files") and of itself
    ("sha256"): what save_agent writes as agent.json, after the files."""
    folder = Path(folder)
    names = REQUIRED_FILES + tuple(n for n in OPTIONAL_FILES if (folder / n).exists())
    meta = {k: v for k, v in meta.items() if k not in ("files", "sha256")}
    meta["files"] = {n: sha256(folder / n) for n in names}
    return {**meta, "sha256": _digest(meta)}


def read_agent_meta(path: str | Path) -> dict:
    """The agent folder's agent.json, checked for its format, its own sha256 and its keys
    (AgentError naming the file and what to do)."""
    path = Path(path)
    where = path / "agent.json"
    try:
        meta = read_json(where, fix=REBUILD)
    except (OSError, DamagedFile) as exc:
        raise AgentError(f"{where} is unreadable ({exc})") from None
    if meta is None:
        raise AgentError(f"{path} holds no agent (no agent.json): build one with the cnmp stage")
    if not isinstance(meta, dict) or meta.get("format") != AGENT_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else f"(a JSON {type(meta).__name__})"
        raise AgentError(f"{where}: agent format {got} is not {AGENT_FORMAT}: {REBUILD}")
    if "sha256" not in meta:
        raise AgentError(f"{where} records no sha256 of its files (an older agent): {REBUILD}")
    if meta["sha256"] != _digest(meta):
        raise AgentError(
            f"{where} does not match its recorded sha256 (edited or damaged): {REBUILD}"
        )
    lacks = [k for k in KEYS if k not in meta]
    if lacks or not isinstance(meta["config"], dict) or not isinstance(meta["files"], dict):
        raise AgentError(f"{where} lacks {', '.join(lacks) or 'a config'}: {REBUILD}")
    return meta


def verify_files(path: str | Path, meta: dict) -> None:
    """AgentError unless the folder's agent files are those agent.json records, with the sha256 it
    records (a file damaged, swapped for another agent's, missing, or left by another agent)."""
    path = Path(path)
    files = meta["files"]
    for name in REQUIRED_FILES + OPTIONAL_FILES:
        f = path / name
        if name not in files:
            if name in REQUIRED_FILES or f.exists():
                raise AgentError(f"{f} is not recorded in {path / 'agent.json'}: {REBUILD}")
            continue
        if not f.is_file():
            raise AgentError(f"{f} is missing: {REBUILD}")
        if sha256(f) != files[name]:
            raise AgentError(
                f"{f} does not match the sha256 agent.json records (damaged, or another "
                f"agent's): {REBUILD}"
            )


def read_agent_config(path: str | Path) -> Config:
    """The config an agent folder was made with (its agent.json), without loading weights."""
    try:
        return from_dict(read_agent_meta(path)["config"])
    except (TypeError, ValueError) as exc:
        raise AgentError(f"{path}/agent.json holds an unreadable config ({exc})") from None
