"""An agent folder's agent.json read without loading its networks (no JAX, no Flax): what the CLI
reads to pick the agent's config before it parses a command line (symjax.act.agent loads the
rest)."""

from __future__ import annotations

import json
from pathlib import Path

from symjax.config import Config, from_dict

AGENT_FORMAT = 1


class AgentError(ValueError):
    """An agent folder that is missing, damaged or made under another config."""


def read_agent_meta(path: str | Path) -> dict:
    """The agent folder's agent.json, checked for its format and its config."""
    path = Path(path)
    try:
        meta = json.loads((path / "agent.json").read_text())
    except FileNotFoundError:
        raise AgentError(
            f"{path} holds no agent (no agent.json): build one with the cnmp stage"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AgentError(f"{path}/agent.json is unreadable ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != AGENT_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise AgentError(f"{path}: agent format {got} is not {AGENT_FORMAT}")
    if not isinstance(meta.get("config"), dict):
        raise AgentError(f"{path}/agent.json records no config: rebuild the agent")
    return meta


def read_agent_config(path: str | Path) -> Config:
    """The config an agent folder was made with (its agent.json), without loading weights."""
    try:
        return from_dict(read_agent_meta(path)["config"])
    except (TypeError, ValueError) as exc:
        raise AgentError(f"{path}/agent.json holds an unreadable config ({exc})") from None
