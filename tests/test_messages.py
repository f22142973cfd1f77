"""What the console script says when things go wrong: `check` on hand-edited results, signals,
file-system errors, a bad environment. Each ends with one line and the documented exit code."""

import contextlib
import copy
import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from symjax.stages import check
from tests.test_reproduce import symjax_cli

QUICK = Path(__file__).resolve().parents[1] / "results" / "quick" / "results.json"


def _set(res, path: tuple, value):
    """A copy of res with the value at `path` (keys and list indices) replaced."""
    if not path:
        return value
    out = copy.deepcopy(res)
    d = out
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return out


def _edit(res: dict, dotted: str, value) -> dict:
    """_set at a dotted path ("a.b.0": item 0 of the list at a.b)."""
    path, d = [], res
    for k in dotted.split("."):
        k = int(k) if isinstance(d, list) else k
        path.append(k)
        d = d[k] if isinstance(d, dict | list) and (isinstance(d, list) or k in d) else None
    return _set(res, tuple(path), value)


ONE = "task1_error_cm.cube.ours"  # a summary over one run (the quick preset runs once)
EDITS = [
    (f"{ONE}.mean", True, f"{ONE}.mean = True is no finite number"),
    (f"{ONE}.mean", 9.5, f"{ONE}.mean = 9.5 is not the mean of its runs"),
    (f"{ONE}.std", 1.5, f"{ONE}.std = 1.5 is not the spread of its runs"),
    (f"{ONE}.runs", [1.0, 2.0], f"{ONE}: 2 runs, the quick config runs 1 (plan.runs)"),
    (f"{ONE}.n", 99, f"{ONE}.n = 99, the quick config runs 100 tests"),
    (f"{ONE}.runs", "3.1", f"{ONE}.runs = '3.1' is no list"),
    (f"{ONE}.runs.0", "3.1", f"{ONE}.runs = ['3.1'] holds values that are no finite numbers"),
    (f"{ONE}.n", True, f"{ONE}.n = True is no test count"),
    ("effect_error_cm.ours.runs", [4.0, 4.0],
     "effect_error_cm.ours: 2 runs, the quick config trains 1 seed(s)"),
    ("task1_error_cm", [1, 2], "task1_error_cm: expected a section"),
    ("planner", [1, 2], "planner: expected a section"),
    ("planner.median_ms", "fast", "planner: median/p95 inconsistent"),
    ("timing_s.total", "1 h", "timing_s.total = '1 h'"),
    ("task_pvalues.task1.cube", "0.01", "task_pvalues.task1.cube = '0.01' is no probability"),
    ("fewshot.torus", "2", "fewshot.torus: expected {effect_symbol, ...}"),
    ("bit_ablation.4.plan_time_ms", "1", "bit_ablation.4.plan_time_ms = '1' is no time"),
    ("preset", ["quick"], "preset ['quick'] is none of"),
]  # fmt: skip


def test_the_committed_quick_results_pass():
    assert check.main(QUICK) == []


@pytest.mark.parametrize("where,value,needle", EDITS)
def test_check_names_each_edited_value(tmp_path, where, value, needle):
    path = tmp_path / "results.json"
    path.write_text(json.dumps(_edit(json.loads(QUICK.read_text()), where, value)))
    found = check.main(path)
    assert any(needle in line for line in found), found


def test_check_holds_counts_to_the_config_beside_the_results(tmp_path):
    """A run made with --plan.runs 2 records it in config.json: its summaries need two runs."""
    res = json.loads(QUICK.read_text())
    cfg = json.loads((QUICK.parent / "config.json").read_text())
    cfg["plan"]["runs"] = 2
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "results.json").write_text(json.dumps(res))
    found = check.main(tmp_path / "results.json")
    assert f"{ONE}: 1 runs, the quick config runs 2 (plan.runs)" in found


def _nodes(x, path=()):
    """Every path into x, below the top level through the first item of each dict and list only
    (the others have its layout)."""
    yield path
    items = (
        list(x.items())
        if isinstance(x, dict)
        else list(enumerate(x))
        if isinstance(x, list)
        else []
    )
    for k, v in items if not path else items[:1]:
        yield from _nodes(v, (*path, k))


def test_check_never_fails_on_a_value_of_another_type():
    """Every section and value of the quick results, in turn, replaced by each JSON type: check
    lists problems and never raises."""
    res = json.loads(QUICK.read_text())
    cfg = check.run_config(QUICK, res)
    for path in _nodes(res):
        for value in ("x", [], True, None, {}, -1):
            edited = _set(res, path, value)
            assert isinstance(check.problems(edited, cfg=cfg), list)
            if isinstance(edited, dict):
                check.acting_problems(edited)


@pytest.mark.slow  # ~6 s: the console script loads every stage; check.main above is its logic
def test_check_through_the_console_lists_problems(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("[1, 2]")
    res = symjax_cli("check", str(path))
    assert res.returncode == 1, res.stderr
    assert (
        res.stderr == "results check: results: expected a JSON object {key: section}, got [1, 2]\n"
    )
    assert res.stdout == f"{path}: 1 problem(s)\n"


# --- signals: the console script, stopped while a debug collect writes its dataset ----------


def _collect_then(tmp_path, sig: int, ignore_sigint: bool = False):
    """A debug collect as a subprocess, sent `sig` once its manifest is written -> (result, out).
    ignore_sigint: started as a shell starts a background job, SIGINT ignored."""
    import time

    out = tmp_path / "data"
    exe = Path(sys.executable).with_name("symjax")

    def background() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen(
        # 16 waves of 8 interactions: the signal comes well before the last, however loaded
        [str(exe), "collect", "--preset", "debug", "--out", str(out), "--quiet",
         "--collect.per-object", "64"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        preexec_fn=background if ignore_sigint else None,
    )  # fmt: skip
    t0 = time.monotonic()
    while not (out / "manifest.json").exists() and proc.poll() is None:
        assert time.monotonic() - t0 < 120, "collect wrote no manifest"
        time.sleep(0.05)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), out


@pytest.mark.parametrize(
    "sig,code,ignored",
    [(signal.SIGTERM, 143, False), (signal.SIGINT, 130, True),
     pytest.param(signal.SIGINT, 130, False, marks=pytest.mark.slow)],
)  # fmt: skip
def test_a_signal_ends_the_command_saying_what_is_done(tmp_path, sig, code, ignored):
    res, out = _collect_then(tmp_path, sig, ignored)
    assert res.returncode == code, (res.returncode, res.stderr[-2000:])
    name = signal.Signals(sig).name
    assert re.fullmatch(
        rf"symjax collect: interrupted \({name}\): \d+ of \d+ shards are written in {out}; "
        r"run the same command again to resume\n",
        res.stderr,
    ), res.stderr


def test_a_signal_whose_exception_python_swallowed_still_ends_the_command():
    import threading
    import time
    import types

    from symjax.failures import Interrupted, held_back, raise_on_signals, restore_signals

    hooks = sys.unraisablehook, threading.excepthook  # held_back leaves its own on an exception
    old = raise_on_signals()
    try:
        for context in (held_back, contextlib.nullcontext):  # the command's hook, and Python's
            # the handler raised inside a finaliser: Python reports the exception and goes on
            report = types.SimpleNamespace(
                exc_type=Interrupted, exc_value=Interrupted(15), exc_traceback=None,
                err_msg=None, object=None,
            )  # fmt: skip
            with pytest.raises(Interrupted) as caught, context():
                sys.unraisablehook(report)
                time.sleep(1)  # the main thread's next check raises it
            assert caught.value.signum == signal.SIGTERM
    finally:
        restore_signals(old, exiting=False)
        sys.unraisablehook, threading.excepthook = hooks


# --- the environment: named, with what to set, before anything imports on it ----------------


def _cli_env(**env) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("symjax")
    env = {**os.environ, "JAX_PLATFORMS": "cpu", **env}
    cmd = [str(exe), "check", str(QUICK)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)


def test_a_bad_mujoco_gl_is_named_with_what_to_set():
    res = _cli_env(MUJOCO_GL="bogus")
    assert res.returncode == 2 and res.stderr == (
        "symjax check: error: MUJOCO_GL=bogus is no OpenGL backend MuJoCo knows: set "
        "MUJOCO_GL=egl (GPU) or osmesa (software), or unset it\n"
    ), res.stderr


@pytest.mark.parametrize("platform", [
    "tpu",  # no machine of these tests has one
    pytest.param("cuda", marks=pytest.mark.skipif(shutil.which("nvidia-smi") is not None,
                                                  reason="a GPU machine starts cuda")),
])  # fmt: skip
def test_a_jax_platform_this_machine_lacks_is_named_with_what_to_set(platform):
    """(JAX says AssertionError, no words, for cuda without its plugin.)"""
    res = _cli_env(JAX_PLATFORMS=platform)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.splitlines()) == 1, res.stderr
    assert res.stderr.startswith(f"symjax check: error: JAX_PLATFORMS={platform}: JAX cannot start")
    assert res.stderr.endswith("; set JAX_PLATFORMS=cpu, or unset it to let JAX choose\n")


# --- the file system: one line naming the path, also under orbax's wrapping ------------------

# what orbax raised training into a full disk (tensorstore's text of the OS error)
ORBAX_FULL = ValueError(
    'RESOURCE_EXHAUSTED: Error writing local file "/runs/t/ours/ckpt/last/1.orbax-checkpoint-tmp/'
    'default.orbax-checkpoint-tmp/_sharding": Failed writing: "/runs/t/ours/ckpt/last/1.orbax-'
    'checkpoint-tmp/default.orbax-checkpoint-tmp/_sharding.__lock": Failed to write 18483 bytes '
    "to file 6: No space left on device [os_error_code='28'] [tensorstore_spec='{\"driver\"}']"
)


def _wrapped(inner: Exception) -> Exception:
    try:
        try:
            raise inner
        except Exception as exc:
            raise RuntimeError("save failed") from exc
    except RuntimeError as outer:
        return outer


@pytest.mark.parametrize("exc,line", [
    (OSError(errno.ENOSPC, "No space left on device", "/runs/d/shard-00003.npz"),
     "No space left on device: /runs/d/shard-00003.npz (free space there or write elsewhere)"),
    (_wrapped(OSError(errno.EROFS, "Read-only file system", "/mnt/ro/t")),
     "Read-only file system: /mnt/ro/t (the file system is read-only: write elsewhere)"),
    (PermissionError(errno.EACCES, "Permission denied", "/runs/x"),
     "Permission denied: /runs/x (write elsewhere or change the folder's permissions)"),
    (_wrapped(ORBAX_FULL),
     "No space left on device: /runs/t/ours/ckpt/last/1 (free space there or write elsewhere)"),
    (ValueError("train.lr must be > 0"), None),
])  # fmt: skip
def test_file_system_errors_are_told_apart_and_name_their_path(exc, line):
    from symjax.failures import file_system_error

    assert file_system_error(exc) == line


def test_a_full_disk_under_orbax_is_one_line_through_the_console_entry(tmp_path, capsys,
                                                                       monkeypatch):  # fmt: skip
    """cli.main as the console script calls it, its train command raising what orbax raised
    (the library's own logs of it held back)."""
    import logging

    from symjax import cli, cli_commands

    def full_disk(args, cfg):
        logging.getLogger("absl").error("_SignalingThread.run() raised an exception: ...")
        raise _wrapped(ORBAX_FULL)

    monkeypatch.setitem(cli_commands.COMMANDS, "train", full_disk)
    monkeypatch.delenv("SYMJAX_TRACEBACK", raising=False)
    code = cli.main(["train", "--preset", "debug", "--data", str(tmp_path / "d"), "--out",
                     str(tmp_path / "t"), "--quiet"])  # fmt: skip
    err = capsys.readouterr().err
    assert (code, err) == (2, "symjax train: error: No space left on device: /runs/t/ours/ckpt/"
                              "last/1 (free space there or write elsewhere)\n")  # fmt: skip


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder anyway")
def test_a_read_only_output_folder_is_one_line(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        res = symjax_cli("collect", "--preset", "debug", "--out", str(ro / "data"))
    finally:
        ro.chmod(0o700)
    assert res.returncode == 2 and len(res.stderr.splitlines()) == 1, res.stderr
    assert "Permission denied" in res.stderr and str(ro) in res.stderr


def test_library_error_reports_are_held_back_only_when_the_command_fails(capsys):
    import logging

    from symjax.failures import held_back

    with held_back():
        logging.getLogger("absl").error("a retried write failed")
    assert "a retried write failed" in capsys.readouterr().err  # it succeeded: shown after
    with pytest.raises(OSError), held_back():
        logging.getLogger("absl").error("the write failed")
        raise OSError(errno.ENOSPC, "No space left on device")
    assert capsys.readouterr().err == ""  # the command's own line tells it


# --- flags a loaded agent cannot take ----------------------------------------------------------

AGENT = str(QUICK.parent / "plan" / "agent")


@pytest.mark.parametrize("flag,value,line", [
    ("--plan.support-threshold", "1",
     f"--plan.support-threshold cannot take effect on a loaded agent: {AGENT} was built with "
     "plan.support_threshold = 3; drop the flag, or build an agent with it (symjax train and "
     "symjax cnmp)"),
    ("--dp.epochs", "3", "--dp.epochs: symjax plan does not read dp.epochs; drop it"),
])  # fmt: skip
def test_plan_refuses_a_flag_its_agent_cannot_take(flag, value, line):
    res = symjax_cli("plan", "--agent", AGENT, "--task", "1", "--object", "cube", flag, value)
    assert (res.returncode, res.stderr) == (2, f"symjax plan: error: {line}\n"), res.stderr


def test_plan_takes_the_flags_it_plans_with():
    from symjax.cli import build_parser, resolve_config

    argv = ["plan", "--agent", AGENT, "--plan.d-max", "2", "--plan.support-threshold", "3"]
    args, overrides = build_parser("quick").parse_known_args(argv)
    cfg = resolve_config(args, overrides)
    assert cfg.plan.d_max == 2 and cfg.plan.support_threshold == 3  # the agent's own: no change


@pytest.mark.parametrize("override,line", [
    (["--train.lr", "abc"], "Error parsing --train.lr: could not convert string to float: 'abc'"),
    (["--train.lrr", "3"], "Unrecognized options: --train.lrr, 3 (perhaps --train.lr)"),
    (["--plan.fewshot-cover", "maybe"], "invalid choice 'maybe' for argument "
     "'--plan.fewshot-cover'. Expected one of ('True', 'False')."),
])  # fmt: skip
def test_an_override_the_parser_refuses_is_one_line(tmp_path, override, line):
    res = symjax_cli("train", "--data", str(tmp_path / "none"), *override)
    assert (res.returncode, res.stderr) == (2, f"symjax train: error: {line}\n"), res.stderr


def test_a_bool_override_takes_the_value_its_help_shows():
    from symjax.cli import build_parser, resolve_config

    for value, want in (("False", False), ("True", True)):
        argv = ["train", "--data", "x", "--model.action-velocity", value]
        args, overrides = build_parser("quick").parse_known_args(argv)
        assert resolve_config(args, overrides).model.action_velocity is want


# --- counts: a dataset that this machine could not hold in training is refused at collect -----


def test_a_dataset_larger_than_the_memory_is_refused_saying_how_many_fit():
    import dataclasses

    from symjax.config import get_config
    from symjax.validate import ConfigError, check_fits, row_bytes

    cfg = get_config("paper")
    assert row_bytes(cfg) == 19_828  # a 64 px float32 depth image and 50 x 17 floats dominate
    check_fits(cfg, memory=10**9)  # 5 x 1000 rows: 0.1 GB
    big = dataclasses.replace(cfg, collect=dataclasses.replace(cfg.collect, per_object=20_000))
    with pytest.raises(ConfigError, match=r"this machine has 1\.0 GB: at most 10,086 per object"):
        check_fits(big, memory=10**9)


def test_collect_refuses_what_no_machine_holds_before_writing(tmp_path):
    out = tmp_path / "data"
    res = symjax_cli("collect", "--preset", "debug", "--out", str(out),
                     "--collect.per-object", "1000000", "--sim.depth-size", "512")  # fmt: skip
    assert res.returncode == 2, res.stderr
    line = r"symjax collect: error: collect\.per_object = 1,000,000 x 2 objects is [\d.]+ GB "
    assert re.fullmatch(line + r"in memory .* at most [\d,]+ per object fit\n", res.stderr)
    assert not out.exists()
