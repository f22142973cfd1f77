"""How a console command ends when it cannot finish: one line for a signal, a bad environment or
the file system, and the libraries' own reports of the failure held back (SYMJAX_TRACEBACK=1)."""

from __future__ import annotations

import _thread
import contextlib
import errno
import logging
import os
import platform
import re
import signal
import sys
import threading
import traceback
from pathlib import Path

from symjax.io import read_json

# MUJOCO_GL values mujoco accepts (mujoco/rendering/classic/gl_context.py), by system
_GL = (
    "disable",
    "disabled",
    "off",
    "false",
    "0",
    "enable",
    "enabled",
    "on",
    "true",
    "1",
    "glfw",
    "",
)
_GL_SYSTEM = {"Linux": ("glx", "egl", "osmesa"), "Windows": ("wgl",), "Darwin": ("cgl",)}
# what to do about a file-system errno
_ADVICE = {
    errno.ENOSPC: "free space there or write elsewhere",
    errno.EDQUOT: "free space there or write elsewhere",
    errno.EROFS: "the file system is read-only: write elsewhere",
    errno.EACCES: "write elsewhere or change the folder's permissions",
    errno.EPERM: "write elsewhere or change the folder's permissions",
}
_FS_ERRNOS = set(_ADVICE) | {errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.EIO,
                             errno.ENAMETOOLONG, errno.EMFILE, errno.ENFILE}  # fmt: skip
# tensorstore (under orbax) reports an OS error as text: ... "<path>" ... [os_error_code='28']
_OS_CODE = re.compile(r"\[os_error_code='(\d+)'\]")
_QUOTED_PATH = re.compile(r'"(/[^"]+)"')


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised in the main thread; exit status 128 + the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise(signum: int, frame) -> None:
    raise Interrupted(signum)


def raise_on_signals() -> dict:
    """SIGINT and SIGTERM raise Interrupted: SIGTERM's default ends the process without a word
    or a cleanup, and a shell starts a background job with SIGINT ignored. -> the handlers they
    had (for restore_signals)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    if not getattr(sys.unraisablehook, "interrupts_again", False):
        sys.unraisablehook = _unraisable(sys.unraisablehook)
    return {sig: signal.signal(sig, _raise) for sig in (signal.SIGINT, signal.SIGTERM)}


def _unraisable(hook):
    """sys.unraisablehook that gives a swallowed Interrupted back to the main thread."""

    def unraisable(u) -> None:
        if not interrupt_again(u.exc_value):
            hook(u)

    unraisable.interrupts_again = True
    return unraisable


def interrupt_again(exc: BaseException | None) -> bool:
    """A signal's Interrupted that Python could not raise (its handler ran inside a finaliser or
    a callback, whose exception is only reported): sent to the main thread again, where the
    handler raises it in the command's own code. -> whether exc was one."""
    if not isinstance(exc, KeyboardInterrupt):
        return False
    _thread.interrupt_main(getattr(exc, "signum", signal.SIGINT))
    return True


def restore_signals(old: dict, exiting: bool) -> None:
    """After a command: the handlers `old` back, or, when the process is exiting, SIGINT and
    SIGTERM ignored, so that a signal during the interpreter's shutdown (the command is done)
    changes neither the exit status nor the output."""
    for sig, handler in old.items():
        signal.signal(sig, signal.SIG_IGN if exiting else handler)


def exit_code(exc: KeyboardInterrupt) -> int:
    """130 for SIGINT (and a plain KeyboardInterrupt), 143 for SIGTERM."""
    return 128 + getattr(exc, "signum", signal.SIGINT)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def environment_problem() -> str | None:
    """MUJOCO_GL or JAX_PLATFORMS set to what this machine cannot start, in one line naming the
    variable and what to set it to (None when both are fine). Starts JAX's backend."""
    gl = os.environ.get("MUJOCO_GL")
    if gl is not None and gl.lower().strip() not in _GL + _GL_SYSTEM.get(platform.system(), ()):
        return (
            f"MUJOCO_GL={gl} is no OpenGL backend MuJoCo knows: set MUJOCO_GL=egl (GPU) or "
            "osmesa (software), or unset it"
        )
    platforms = os.environ.get("JAX_PLATFORMS")
    if platforms:
        import jax  # lazy: only a command that runs imports JAX

        try:
            jax.devices()
        except Exception as exc:  # JAX says little: an AssertionError for a missing plugin
            return (
                f"JAX_PLATFORMS={platforms}: JAX cannot start it on this machine "
                f"({_first_line(exc)}); set JAX_PLATFORMS=cpu, or unset it to let JAX choose"
            )
    return None


def _chain(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def _checkpoint_path(path: str) -> str:
    """A path inside orbax's temporary checkpoint folder, as the checkpoint it was writing."""
    parts = Path(path).parts
    for i, part in enumerate(parts):
        if part.endswith(".orbax-checkpoint-tmp"):
            return str(Path(*parts[:i], part.removesuffix(".orbax-checkpoint-tmp")))
    return path


def file_system_error(exc: BaseException) -> str | None:
    """'<what>: <path> (<what to do>)' when exc is, or wraps, a file-system error (an OSError, or
    tensorstore's text of one under orbax); None otherwise."""
    for e in _chain(exc):
        if isinstance(e, OSError) and e.errno in _FS_ERRNOS:
            code, path = e.errno, e.filename
        elif (m := _OS_CODE.search(str(e))) and int(m[1]) in _FS_ERRNOS:
            found = _QUOTED_PATH.findall(str(e))
            code, path = int(m[1]), _checkpoint_path(found[-1]) if found else None
        else:
            continue
        where = f": {path}" if path else ""
        advice = f" ({_ADVICE[code]})" if code in _ADVICE else ""
        return f"{os.strerror(code)}{where}{advice}"
    return None


def one_line(exc: BaseException) -> str:
    """str(exc) on one line, without tensorstore's spec dump."""
    text = re.sub(r"\s*\[tensorstore_spec=.*", "", str(exc), flags=re.S)
    return " ".join(text.split()) or type(exc).__name__


def finished(command: str | None, out: str | None) -> str:
    """What an interrupted command leaves done in `out`, and how to go on, for its one line."""
    again = "run the same command again to resume"
    try:
        out_path = Path(out) if out else None
        if command == "collect" and out_path and (out_path / "manifest.json").exists():
            m = read_json(out_path / "manifest.json")
            return f"{len(m['shards'])} of {len(m['plan'])} shards are written in {out}; {again}"
        if command == "reproduce" and out_path and (out_path / "stages.json").exists():
            state = read_json(out_path / "stages.json")
            done = [s for s, d in state.items() if isinstance(d, dict) and d.get("done")]
            return f"stages done in {out}: {', '.join(done) or 'none'}; {again}"
        if command == "train" and out_path:
            done = sorted(p.parent.name for p in out_path.glob("*/effect_errors.json"))
            return (
                f"variants finished in {out}: {', '.join(done) or 'none'}, the others resume "
                f"from their last checkpoint; {again}"
            )
        if command in ("collect", "reproduce", "cnmp", "baseline") and out_path:
            return f"what is finished in {out} is kept; {again}"
    except (OSError, ValueError, KeyError, TypeError):  # the line must come out, whatever is there
        pass
    return "nothing to resume; run it again" if command else "nothing was run"


class _Hold(logging.Filter):
    """Keeps the ERROR records of the loggers it filters, in `held`."""

    def __init__(self) -> None:
        super().__init__()
        self.held: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.ERROR:
            return True
        self.held.append(logging.Formatter("%(levelname)s:%(name)s:%(message)s").format(record))
        return False


_HOLD = _Hold()  # one: a command that failed leaves it on, the next call starts it afresh
_LOGGERS = ("absl", "asyncio")


@contextlib.contextmanager
def held_back():
    """Hold back the error reports orbax, tensorstore and asyncio print from their threads
    (logs, thread and unraisable exceptions): printed after a command that succeeds anyway;
    after one that fails, whose own line says what went wrong, kept back until the process
    ends (asyncio reports its orphaned futures at exit)."""
    if os.environ.get("SYMJAX_TRACEBACK"):
        yield
        return
    held = _HOLD.held = []
    for name in _LOGGERS:
        if _HOLD not in logging.getLogger(name).filters:
            logging.getLogger(name).addFilter(_HOLD)
    hooks = threading.excepthook, sys.unraisablehook

    def thread_hook(a) -> None:
        held.append("".join(traceback.format_exception(a.exc_type, a.exc_value, a.exc_traceback)))

    def unraisable_hook(u) -> None:
        held.append("".join(traceback.format_exception(u.exc_type, u.exc_value, u.exc_traceback)))

    threading.excepthook, sys.unraisablehook = thread_hook, _unraisable(unraisable_hook)
    yield  # an exception here leaves everything held back
    threading.excepthook, sys.unraisablehook = hooks
    for name in _LOGGERS:
        logging.getLogger(name).removeFilter(_HOLD)
    for text in held:
        print(text, file=sys.stderr)
