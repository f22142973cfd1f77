"""Atomic file writes, JSON in and out, sha256 of files: a half-written file never replaces a
good one, and a damaged one is named when read."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

# what a damaged file the project wrote (config.json, stages.json, results.json) asks for
REDO = "delete it and run the same command again (the stage that writes it runs again)"
# what a broken line of a training log (metrics.jsonl) asks for
LOG_FIX = (
    "delete that line, or run the training command again (a resume drops a half-written last line)"
)


class DamagedFile(ValueError):
    """A file the project wrote that cannot be trusted (not JSON, half-written, changed since it
    was written); the message names the file and says what to do."""


def _fsync_dir(path: Path) -> None:
    try:  # makes the rename durable; some platforms cannot open directories
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()  # what open() would give a new file (mkstemp gives 0600)


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Calls write(fileobj) on a temp file next to `path`, fsyncs, then renames it over `path`
    (a crash leaves the old file or the new one, and no temp file behind)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f"{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _MODE)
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


def read_jsonl(path: str | Path, fix: str = REDO) -> list:
    """The rows of a JSON-lines file, blank lines skipped (DamagedFile naming the file and line,
    and `fix`, when one is no JSON)."""
    out = []
    for i, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise DamagedFile(
                f"{path}:{i} is not a JSON record ({exc.msg}; damaged or half-written): {fix}"
            ) from None
    return out


def read_json(path: str | Path, missing: Any = None, fix: str = REDO) -> Any:
    """The JSON at path; `missing` when there is no file. DamagedFile (naming the file, and `fix`)
    when it is not JSON (the one JSON loader of the files the project writes)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        return missing
    except UnicodeDecodeError:
        raise DamagedFile(f"{path} is not text (damaged): {fix}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DamagedFile(
            f"{path} is not valid JSON ({exc.msg}, line {exc.lineno}; damaged or half-written): "
            f"{fix}"
        ) from None


def sha256(path: str | Path) -> str:
    """The hex sha256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_sha256(path: str | Path, want: str | None, fix: str) -> None:
    """DamagedFile naming `path` and `fix` unless the file exists and its sha256 is `want`."""
    path = Path(path)
    if not path.is_file():
        raise DamagedFile(f"{path} is missing: {fix}")
    if sha256(path) != want:
        raise DamagedFile(f"{path} does not match the sha256 recorded when it was written: {fix}")
