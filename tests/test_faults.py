"""A hostile user at the console script: bad values, bad files, concurrent writers, edited inputs,
resumes under another config. Each gets one line naming the problem (exit 2) and leaves nothing
that blocks a correct rerun."""

import json
import re
import shutil
import subprocess

import pytest

from symjax.sim.objects import MJCF_DIR
from tests.test_reproduce import symjax_cli


def refused(res: subprocess.CompletedProcess, *words: str) -> None:
    """Exit 2 with one stderr line that holds every word and no traceback."""
    assert res.returncode == 2, (res.returncode, res.stdout[-500:], res.stderr[-2000:])
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    for w in words:
        assert w in lines[0], lines[0]


BAD_VALUES = [
    ("--collect.per-object", "0", "collect.per_object"),
    ("--collect.per-object", "-3", "collect.per_object"),
    ("--collect.shard-size", "-2", "collect.shard_size"),
    ("--collect.shard-size", "0", "collect.shard_size"),
    ("--sim.duration-s", "0", "sim.duration_s"),
    ("--train.lr", "-1", "train.lr"),
    ("--train.epochs", "0", "train.epochs"),
    ("--train.batch-size", "0", "train.batch_size"),
    ("--sim.timestep", "0.001", "sim.timestep"),
    ("--sim.workspace-x", "1.4 1.9", "sim.workspace"),
    ("--plan.bounds-y", "0.3 -0.3", "plan.bounds_y"),
    ("--plan.bounds-x", "0.5 0.95", "must contain sim.workspace"),
    ("--plan.fewshot-rule", "vague", "plan.fewshot_rule"),
    ("--dp.sampler", "euler", "dp.sampler"),
    ("--train.seeds", "0 0", "train.seeds repeats 0"),
    ("--collect.seed", str(2**70), "collect.seed must be a whole number"),
    ("--train.split-seed", "-1", "train.split_seed"),
    ("--collect.per-object", str(10**12), "collect.per_object must be at most"),
    ("--collect.objects", "cube cube", "names an object twice"),
    ("--plan.risk-weight", "-0.5", "plan.risk_weight"),
]
# through the console script in the default run: one per kind of check (the rest are slow there
# and checked in-process below, where the same config and the same check_config run)
CONSOLE = {0, 5, 8, 9, 12, 14, 18}


@pytest.mark.parametrize(
    "flag,value,field",
    [pytest.param(*case, marks=() if i in CONSOLE else pytest.mark.slow)
     for i, case in enumerate(BAD_VALUES)],
)  # fmt: skip
def test_bad_values_are_refused_before_any_file_is_written(tmp_path, flag, value, field):
    out = tmp_path / "data"
    refused(symjax_cli("collect", "--preset", "debug", "--out", str(out), flag, *value.split()),
            field)  # fmt: skip
    assert not out.exists()


@pytest.mark.parametrize("flag,value,field", BAD_VALUES)
def test_every_bad_value_is_refused_naming_its_field(flag, value, field):
    """The check the console script runs before any file is written (cli_commands.check_config),
    on the config its flags give (tyro over the preset, as cli.resolve_config)."""
    import tyro

    from symjax.cli_commands import check_config
    from symjax.config import Config, get_config
    from symjax.validate import ConfigError

    cfg = tyro.cli(Config, default=get_config("debug"), args=[flag, *value.split()])
    with pytest.raises(ConfigError, match=re.escape(field)):
        check_config(cfg)


def _object(tmp_path, name: str, geom: str) -> str:
    path = tmp_path / f"{name}.xml"
    path.write_text(
        f'<mujoco><worldbody><body name="{name}"><freejoint/>{geom}</body></worldbody></mujoco>'
    )
    return str(path)


def test_objects_the_scene_cannot_hold_are_refused(tmp_path):
    huge = _object(tmp_path, "huge", '<geom type="box" size="1 1 0.5" mass="1"/>')
    refused(symjax_cli("collect", "--preset", "debug", "--out", str(tmp_path / "d"),
                       "--objects", huge), "huge.xml", "at most")  # fmt: skip
    weightless = _object(tmp_path, "light", '<geom type="box" size="0.02 0.02 0.02" mass="0"/>')
    refused(symjax_cli("collect", "--preset", "debug", "--out", str(tmp_path / "d"),
                       "--objects", weightless), "positive mass", "mass 0")  # fmt: skip
    assert not (tmp_path / "d").exists()


def test_two_object_files_of_one_name_are_refused(tmp_path):
    other = _object(tmp_path, "cube", '<geom type="box" size="0.03 0.03 0.03" mass="0.1"/>')
    refused(symjax_cli("collect", "--preset", "debug", "--out", str(tmp_path / "d"),
                       "--objects", "cube", other), "both named 'cube'")  # fmt: skip
    assert not (tmp_path / "d").exists()


def test_file_system_errors_are_one_line(tmp_path):
    refused(symjax_cli("collect", "--preset", "debug", "--out", "/proc/symjax/data"), "/proc")
    blocker = tmp_path / "file"
    blocker.write_text("x")  # --out below a file, not a folder
    refused(symjax_cli("collect", "--preset", "debug", "--out", str(blocker / "data")), "file")


def test_a_second_writer_into_one_folder_is_refused(tmp_path):
    out = tmp_path / "data"
    holder = subprocess.Popen(
        ["python", "-c",
         "import sys, time; from symjax.lock import acquire; acquire(sys.argv[1]); "
         "print('held', flush=True); time.sleep(60)", str(out)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        refused(symjax_cli("collect", "--preset", "debug", "--out", str(out)),
                "in use by another symjax process", f"pid {holder.pid}")  # fmt: skip
    finally:
        holder.kill()
        holder.wait()
    # the holder's death frees the folder: the same command now runs
    ok = symjax_cli("collect", "--preset", "debug", "--out", str(out), "--quiet",
                    "--collect.per-object", "4", "--collect.backend", "cpu")  # fmt: skip
    assert ok.returncode == 0, ok.stderr


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    """A debug dataset (4 interactions of the cube from an MJCF file copied here, in 2 shards)."""
    root = tmp_path_factory.mktemp("faults")
    obj = root / "mycube.xml"
    shutil.copy(MJCF_DIR / "objects" / "cube.xml", obj)
    args = ("collect", "--preset", "debug", "--out", str(root / "data"), "--objects", str(obj),
            "cube", "--collect.per-object", "4", "--collect.shard-size", "2",
            "--collect.backend", "cpu", "--quiet")  # fmt: skip
    res = symjax_cli(*args)
    assert res.returncode == 0, res.stderr
    return root, obj, args


def _edited(root, tmp_path, edit) -> str:
    """A copy of the dataset with its manifest changed by edit(manifest)."""
    copy = tmp_path / "copy"
    shutil.copytree(root / "data", copy)
    m = json.loads((copy / "manifest.json").read_text())
    edit(m)
    (copy / "manifest.json").write_text(json.dumps(m))
    return str(copy)


def _train(data: str, out) -> subprocess.CompletedProcess:
    return symjax_cli("train", "--preset", "debug", "--data", data, "--out", str(out),
                      "--variant", "ours", "--seeds", "0", "--train.epochs", "2",
                      "--train.stage1-epochs", "1", "--quiet")  # fmt: skip


@pytest.mark.parametrize(
    "what,edit,words",
    [
        ("dropped shard", lambda m: m["shards"].pop(1), ["not listed", "rows lost"]),
        pytest.param("foreign path", lambda m: m["shards"][0].update(file="../shard-00000.npz"),
                     ["listed as file"], marks=pytest.mark.slow),
        pytest.param("swapped objects", lambda m: m["objects"].reverse(),
                     ["the collect plan puts"], marks=pytest.mark.slow),
        pytest.param("duplicated shard", lambda m: m["shards"].append(dict(m["shards"][0],
                     index=9)), ["not in the collect plan"], marks=pytest.mark.slow),
    ],
)  # fmt: skip
def test_a_manifest_that_disagrees_with_its_plan_does_not_load(small_data, tmp_path, what,
                                                                edit, words):  # fmt: skip
    root, _, _ = small_data
    refused(_train(_edited(root, tmp_path, edit), tmp_path / "run"), *words)
    assert not (tmp_path / "run").exists()


def test_an_edited_object_file_cannot_be_resumed_into_its_dataset(small_data, tmp_path):
    root, obj, args = small_data
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    m = json.loads((data / "manifest.json").read_text())
    m["complete"] = False  # as if interrupted
    (data / "manifest.json").write_text(json.dumps(m))
    original = obj.read_text()
    try:
        obj.write_text(original.replace('mass="', 'mass="2'))
        args = list(args)
        args[args.index("--out") + 1] = str(data)
        refused(symjax_cli(*args), "'files' differs")
    finally:
        obj.write_text(original)
    assert symjax_cli(*args).returncode == 0  # the unedited file resumes it


@pytest.mark.slow  # trains a network; the reproduce-level refusal runs in test_reproduce
def test_a_finished_run_is_not_resumed_under_another_config_or_dataset(small_data, tmp_path):
    root, _, _ = small_data
    run = tmp_path / "run"
    first = _train(str(root / "data"), run)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    again = symjax_cli("train", "--preset", "debug", "--data", str(root / "data"), "--out",
                       str(run), "--variant", "ours", "--seeds", "0", "--train.epochs", "2",
                       "--train.stage1-epochs", "1", "--train.lr", "0.5", "--quiet")  # fmt: skip
    refused(again, "train.lr", "0.5")
    other = tmp_path / "other"
    shutil.copytree(root / "data", other)
    m = json.loads((other / "manifest.json").read_text())
    m["config"]["collect"]["seed"] = 7  # another dataset (its identity differs)
    (other / "manifest.json").write_text(json.dumps(m))
    refused(_train(str(other), run), "another dataset")
    refused(symjax_cli("cnmp", "--preset", "debug", "--data", str(other), "--train-dir",
                       str(run), "--out", str(tmp_path / "agent"), "--quiet"),
            "another dataset")  # fmt: skip
    after = {p.name: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    assert {k: v for k, v in after.items() if k != ".symjax.lock"} == {
        k: v for k, v in before.items() if k != ".symjax.lock"
    }


def test_plan_refuses_a_missing_agent_and_one_made_under_other_settings(debug_run, tmp_path):
    _, root, _, _ = debug_run
    refused(symjax_cli("plan", "--preset", "debug", "--agent", str(tmp_path / "none"),
                       "--out", str(tmp_path / "p")), "agent")  # fmt: skip
    res = symjax_cli("plan", "--preset", "debug", "--agent", str(root / "t2" / "agent"),
                     "--out", str(tmp_path / "p"), "--sim.workspace-x", "0.60", "0.61",
                     "--plan.bounds-x", "0.55", "0.65")  # fmt: skip
    refused(res, "--sim.workspace-x cannot take effect on a loaded agent", "sim.workspace_x")


@pytest.mark.slow  # ~15 s: three collects (test_recorded_backend_... keeps the rule)
def test_collect_over_a_dataset_of_the_backend_auto_resolves_to_is_no_other_dataset(
    tmp_path, debug_cfg
):
    """`symjax reproduce` records collect.backend resolved ("cpu"), `symjax collect` asks for
    "auto"; on a machine where auto is cpu both are one dataset, also one recorded as "auto"."""
    import dataclasses

    from symjax.data.collect import collect

    def with_backend(name: str):
        c = dataclasses.replace(debug_cfg.collect, backend=name, per_object=1)
        return dataclasses.replace(debug_cfg, collect=c)

    out = tmp_path / "data"
    first = collect(with_backend("cpu"), out, progress=False)
    again = collect(with_backend("auto"), out, progress=False)  # nothing to collect: complete
    assert again["config"] == first["config"] and again["shards"] == first["shards"]
    assert first["config"]["collect"]["backend"] == "cpu"
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"]["collect"]["backend"] = "auto"  # as a dataset of an older symjax
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert collect(with_backend("cpu"), out, progress=False)["shards"] == first["shards"]


def test_recorded_backend_is_the_resolved_one_unless_the_dataset_recorded_auto(tmp_path):
    from symjax.data.collect import _recorded_backend

    assert _recorded_backend(tmp_path, "cpu") == "cpu"  # no dataset yet: the resolved backend
    for recorded, rows_from, want in (("auto", "cpu", "auto"), ("auto", "mjx", "cpu"),
                                      ("cpu", "cpu", "cpu")):  # fmt: skip
        m = {"schema_version": 1, "shards": [], "backend": rows_from,
             "config": {"collect": {"backend": recorded}}}  # fmt: skip
        (tmp_path / "manifest.json").write_text(json.dumps(m))
        assert _recorded_backend(tmp_path, "cpu") == want, (recorded, rows_from)
