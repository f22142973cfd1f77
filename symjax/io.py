"""Atomic file writes and JSON in and out: a half-written file never replaces a good one."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np


def _fsync_dir(path: Path) -> None:
    try:  # makes the rename durable; some platforms cannot open directories
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Calls write(fileobj) on a temp file next to `path`, fsyncs, then renames it over `path`
    (a crash leaves the old file or the new one, and no temp file behind)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f"{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def write_json(
    path: str | Path,
    obj: Any,
    *,
    indent: int | None = 1,
    sort_keys: bool = True,
    newline: bool = False,
    default: Callable[[Any], Any] | None = None,
) -> Path:
    """obj as JSON at path, atomically; the folder is made when missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(obj, indent=indent, sort_keys=sort_keys, default=default)
    data = (text + ("\n" if newline else "")).encode()
    return atomic_write(path, lambda f: f.write(data))


def write_npz(path: str | Path, compressed: bool = False, **arrays) -> Path:
    """arrays as one .npz (no pickle) at path, atomically; the folder is made when missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save = np.savez_compressed if compressed else np.savez
    return atomic_write(path, lambda f: save(f, **arrays))


def write_jsonl(path: str | Path, rows: list) -> Path:
    """rows as JSON lines at path, atomically; the folder is made when missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows).encode()
    return atomic_write(path, lambda f: f.write(data))


def read_jsonl(path: str | Path) -> list:
    """The rows of a JSON-lines file, blank lines skipped (ValueError naming the file and line
    when one is no JSON)."""
    out = []
    for i, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}:{i} is not a JSON record ({exc.msg})") from None
    return out


def read_json(path: str | Path, missing: Any = None) -> Any:
    """The JSON at path; `missing` when there is no file."""
    path = Path(path)
    return json.loads(path.read_text()) if path.exists() else missing
