"""An exclusive lock per output folder, so that two symjax processes never write into one."""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

LOCK_NAME = ".symjax.lock"
_HELD: dict[Path, int] = {}  # folders this process holds -> descriptor


class LockError(RuntimeError):
    """Another live process holds the folder; the message names it."""


def acquire(folder: str | os.PathLike) -> bool:
    """Takes folder/.symjax.lock (creating the folder) for this process; True when newly taken,
    False when this process held it already. The lock lasts until release() or the end of the
    process (kill -9 included: a stale file never blocks a later run). LockError at once when
    another process holds it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = folder.resolve()
    if key in _HELD:
        return False
    fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise LockError(
            f"{folder} is in use by another symjax process (pid {owner}); wait for it or "
            "choose another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    _HELD[key] = fd
    return True


def release(folder: str | os.PathLike) -> None:
    fd = _HELD.pop(Path(folder).resolve(), None)
    if fd is not None:
        os.close(fd)


def _missing_chain(folder: Path) -> list[Path]:
    """The folder and those of its parents that do not exist yet, deepest first."""
    chain = []
    while not folder.exists() and folder != folder.parent:
        chain.append(folder)
        folder = folder.parent
    return chain


@contextlib.contextmanager
def hold(folder: str | os.PathLike) -> Iterator[None]:
    """Holds the folder's lock (see acquire) for the block; a lock held before stays held. The
    folders the lock created (the folder and its missing parents) are removed again when nothing
    else was written into them, so a command that failed leaves no empty folder behind."""
    folder = Path(folder)
    created = _missing_chain(folder)
    new = acquire(folder)
    try:
        yield
    finally:
        if new:
            release(folder)
            if created and [p.name for p in folder.iterdir()] == [LOCK_NAME]:
                (folder / LOCK_NAME).unlink()
                for d in created:
                    with contextlib.suppress(OSError):  # not empty: something else wrote there
                        d.rmdir()
