"""What a trained run depends on (config sections, dataset content), stored beside it and checked
whenever the run is resumed or loaded, so that a run is never continued under another config."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from symjax.config import Config, differences, with_defaults
from symjax.io import read_json, write_json

NAME = "fingerprint.json"
# fields that choose what to run or how often to save, not what a result is
_FREE = {"train.seeds", "train.variants", "train.checkpoint_every", "cnmp.checkpoint_every",
         "dp.checkpoint_every"}  # fmt: skip


class FingerprintError(ValueError):
    """A run folder that holds a run made under another config or dataset."""


def data_hash(manifest: dict) -> str:
    """sha256 over a dataset's identity: its collect config, objects, files and shard hashes."""
    ident = {k: manifest.get(k) for k in ("config", "objects", "files", "T", "K")}
    ident["shards"] = [(e["index"], e["sha256"]) for e in manifest.get("shards", [])]
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def fingerprint(cfg: Config, sections: tuple[str, ...], manifest: dict) -> dict:
    """The config sections a run depends on (sim always) and its dataset's hash (which covers
    the collect settings)."""
    d = cfg.to_dict()
    conf = {s: d[s] for s in ("sim", *sections)}
    return {"config": conf, "data": data_hash(manifest)}


def check(out: str | Path, fp: dict, write: bool = True) -> None:
    """Refuses (FingerprintError naming the first field) when out holds a run with another
    fingerprint; otherwise records fp there (when `write`)."""
    out = Path(out)
    path = out / NAME
    if path.exists():
        old = read_json(path, fix=f"remove the run folder {out} and train it again")
        conf = with_defaults(old.get("config", {}))  # fields added since: at their defaults
        diff = [f for f in differences(conf, fp["config"]) if f not in _FREE]
        if diff:
            there, now = field_at(conf, diff[0]), field_at(fp["config"], diff[0])
            raise FingerprintError(
                f"{out} holds a run made with another config: {diff[0]} differs "
                f"({there!r} there, {now!r} now); "
                "choose another --out or run it with its own settings"
            )
        if old.get("data") != fp["data"]:
            raise FingerprintError(
                f"{out} holds a run trained on another dataset (its content hash differs); "
                "choose another --out or give it its own --data"
            )
        return
    if write:
        write_json(path, fp)


def require(out: str | Path, fp: dict) -> None:
    """Like check, for a run that must already exist (e.g. --train-dir)."""
    if not (Path(out) / NAME).exists():
        raise FingerprintError(f"{out} holds no finished run of this symjax ({NAME} missing)")
    check(out, fp, write=False)


def field_at(d: dict, dotted: str):
    """The value at a dotted path ("train.lr") of nested dicts, None where a key is missing."""
    for k in dotted.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d
