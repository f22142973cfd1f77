"""Nothing damaged is trusted: flipped bits, truncation, swapped files, garbage JSON and a
half-written checkpoint pair are refused in one line naming the file (or repaired, where a kill
left them), before any of their content is used."""

import json
import shutil
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

from symjax.io import DamagedFile, read_json, read_jsonl
from symjax.train.shell import Checkpoints, Epoch, Run, resume, train_epochs
from tests.test_faults import refused
from tests.test_reproduce import symjax_cli

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "results" / "quick" / "plan" / "agent"
OTHER = ROOT / "results" / "quick" / "ablation" / "s_a6" / "agent"


# ---- checkpoints: a toy run of two folders (state, best), as the effect network's -------------


def _run(out, stop_after=None):
    ckpt = out / "ckpt"
    return Run("toy", out, 4, 2, (ckpt / "last", ckpt / "best"), progress=False,
               stop_after=stop_after)  # fmt: skip


def _step(state, epoch):
    w = state["w"] + (epoch + 1)
    return {"w": w}, Epoch(np.full(2, float(w.sum())), {"val_loss": 1.0})


def _train(run):
    """(state, epochs the body ran) of one call; the best folder holds -w."""
    ckpts = Checkpoints(run)
    init = {"w": jnp.zeros(3)}
    state, start = resume(run, ckpts, init)
    calls = []

    def body(state, epoch):
        calls.append(epoch)
        return _step(state, epoch)

    end = train_epochs(run, ckpts, state or init, start, body, extra=lambda s: ({"b": -s["w"]},))
    return end, calls


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.stat().st_size > 16)


@pytest.mark.parametrize("damage", ["flip", "truncate"])
def test_a_damaged_checkpoint_file_is_refused_naming_it(tmp_path, damage):
    run = _run(tmp_path)
    _train(run)
    victim = _files(tmp_path / "ckpt" / "last" / "4")[-1]
    data = bytearray(victim.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0x10
    else:
        data = data[: len(data) // 2]
    victim.write_bytes(bytes(data))
    with pytest.raises(DamagedFile) as err:
        Checkpoints(run)
    msg = str(err.value)
    assert "\n" not in msg and str(victim) in msg and "sha256" in msg
    assert f"delete {tmp_path / 'ckpt'} and {tmp_path / 'checkpoint.json'}" in msg


@pytest.mark.parametrize("ahead", ["best", "last"])
def test_a_kill_between_the_two_saves_is_resumed_where_an_unbroken_run_ends(tmp_path, ahead):
    whole, _ = _train(_run(tmp_path / "whole"))
    run = _run(tmp_path / "cut", stop_after=2)
    _train(run)  # committed after epoch 2
    # the next save was killed after one folder had written epoch 4 and before the other had
    # (and before the record): what the killed process's orbax left
    folder = tmp_path / "cut" / "ckpt" / ahead
    tree = {"b": -jnp.full(3, 10.0)} if ahead == "best" else {"w": jnp.full(3, 10.0), "epoch": 4}
    mgr = ocp.CheckpointManager(folder)
    mgr.save(4, args=ocp.args.StandardSave(tree))
    mgr.wait_until_finished()
    assert (folder / "4").is_dir()
    for _ in range(2):  # every rerun resumes (once the pair is whole, the second loads it)
        state, calls = _train(_run(tmp_path / "cut"))
    np.testing.assert_array_equal(state["w"], whole["w"])
    assert Checkpoints(run).latest() == 4
    assert sorted(p.name for p in (tmp_path / "cut" / "ckpt" / "best").iterdir()) == ["4"]


def test_a_kill_in_the_first_save_starts_again_and_unrecorded_checkpoints_are_refused(tmp_path):
    run = _run(tmp_path, stop_after=2)
    _train(run)
    record = tmp_path / "checkpoint.json"
    record.write_text(json.dumps({"step": None, "files": {}}))  # killed before the first commit
    state, calls = _train(_run(tmp_path))
    assert calls == [0, 1, 2, 3]
    record.unlink()  # checkpoints no record vouches for (an older version's)
    with pytest.raises(ValueError, match="does not record .* delete"):
        Checkpoints(run)
    record.write_text('{"step": 4, "fi')
    with pytest.raises(DamagedFile, match="checkpoint.json is not valid JSON"):
        Checkpoints(run)


def test_a_half_written_metrics_line_is_dropped_on_resume_and_one_before_it_refused(tmp_path):
    run = _run(tmp_path, stop_after=2)
    _train(run)
    with run.metrics.open("a") as f:
        f.write('{"epoch": 3, "seco')  # a kill while the line was written
    _, calls = _train(_run(tmp_path))
    assert calls == [2, 3]
    assert [r["epoch"] for r in read_jsonl(run.metrics)] == [1, 2, 3, 4]
    lines = run.metrics.read_text().splitlines()
    run.metrics.write_text("\n".join([lines[0], "{garbage", *lines[1:]]) + "\n")
    with pytest.raises(DamagedFile, match=r"metrics.jsonl:2 is not a JSON record"):
        read_jsonl(run.metrics)
    with pytest.raises(DamagedFile, match=r"metrics.jsonl:2 .*delete that line"):
        _train(_run(tmp_path))


def test_the_report_names_a_half_written_metrics_line_and_how_to_mend_it(tmp_path):
    from symjax.stages.figures import find_metrics

    log = tmp_path / "train" / "ours" / "metrics.jsonl"
    log.parent.mkdir(parents=True)
    log.write_text('{"epoch": 1, "train_loss": 0.5}\n{"epoch": 2, "tr')
    with pytest.raises(DamagedFile, match=r"ours/metrics.jsonl:2 is not a JSON record .*a resume"):
        find_metrics(tmp_path)


# ---- agent folders ------------------------------------------------------------------------------


@pytest.fixture
def agent_copy(tmp_path):
    path = tmp_path / "agent"
    shutil.copytree(SHIPPED, path)
    return path


def _refused_agent(path, *words):
    from symjax.act.agent import AgentError, load_agent

    with pytest.raises(AgentError) as err:
        load_agent(path)
    msg = str(err.value)
    assert "\n" not in msg and "rebuild the agent" in msg, msg
    for w in words:
        assert w in msg, msg


def test_an_agent_file_swapped_for_another_agents_or_flipped_is_refused(agent_copy):
    shutil.copy(OTHER / "library.npz", agent_copy / "library.npz")  # another ablation's
    _refused_agent(agent_copy, "library.npz", "another agent's")
    shutil.copy(SHIPPED / "library.npz", agent_copy / "library.npz")
    data = bytearray((agent_copy / "effect_net.npz").read_bytes())
    data[len(data) // 2] ^= 1
    (agent_copy / "effect_net.npz").write_bytes(bytes(data))
    _refused_agent(agent_copy, "effect_net.npz", "does not match the sha256")
    shutil.copy(SHIPPED / "effect_net.npz", agent_copy / "effect_net.npz")
    (agent_copy / "cnmp_state.npz").unlink()
    _refused_agent(agent_copy, "cnmp_state.npz", "is missing")


@pytest.mark.parametrize(
    "edit,words",
    [
        (lambda m: [m], ["format (a JSON list)"]),
        (lambda m: {k: v for k, v in m.items() if k != "sha256"}, ["records no sha256"]),
        (lambda m: {**m, "seed": 1}, ["does not match its recorded sha256"]),
        ("config", ["lacks config"]),
        ("effect_norm", ["lacks effect_norm"]),
        ("garbage", ["is not valid JSON"]),
    ],
)
def test_an_agent_json_that_is_damaged_or_lacks_a_key_is_refused(agent_copy, edit, words):
    from symjax.act.agent_meta import seal

    meta = read_json(agent_copy / "agent.json")
    where = agent_copy / "agent.json"
    if edit == "garbage":
        where.write_text(where.read_text()[:100])
    elif isinstance(edit, str):  # written so by a writer that forgot it: its hashes hold
        where.write_text(json.dumps(seal({k: v for k, v in meta.items() if k != edit}, agent_copy)))
    else:
        where.write_text(json.dumps(edit(meta)))
    _refused_agent(agent_copy, "agent.json", *words)


def test_the_shipped_agents_record_the_hashes_of_their_files():
    from symjax.act.agent_meta import read_agent_meta, verify_files

    for path in sorted((ROOT / "results").rglob("agent/agent.json")):
        verify_files(path.parent, read_agent_meta(path.parent))


# ---- the one JSON loader, datasets -------------------------------------------------------------


def test_garbage_json_names_the_file_and_what_to_do(tmp_path):
    for name in ("config.json", "stages.json", "results.json"):
        (tmp_path / name).write_text('{"collect": {"backend": ')
        with pytest.raises(DamagedFile) as err:
            read_json(tmp_path / name)
        assert str(err.value).startswith(f"{tmp_path / name} is not valid JSON")
        assert "delete it and run the same command again" in str(err.value)
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(DamagedFile, match="bin.json is not text"):
        read_json(tmp_path / "bin.json")
    assert read_json(tmp_path / "none.json", {}) == {}


@pytest.mark.parametrize(
    "edit,words",
    [
        (lambda m: (m.pop("plan"), m["shards"].pop(1)), ["no collect 'plan'"]),
        (lambda m: m["shards"][0].pop("index"), ["shard entry 0"]),
        (lambda m: m["shards"][1].update(index="1"), ["shard entry 1"]),
    ],
)
def test_a_manifest_without_its_plan_or_with_a_bad_entry_does_not_load(tmp_path, edit, words):
    from symjax.data.dataset import DatasetError, load_dataset
    from tests.test_dataset import write

    write(tmp_path)
    m = read_json(tmp_path / "manifest.json")
    edit(m)
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError) as err:
        load_dataset(tmp_path)
    assert all(w in str(err.value) for w in words) and "run collect again" in str(err.value)


# ---- through the console script ---------------------------------------------------------------


@pytest.mark.slow  # ~15 s: one console run
def test_plan_refuses_an_agent_with_another_agents_library(agent_copy, tmp_path):
    shutil.copy(OTHER / "library.npz", agent_copy / "library.npz")
    res = symjax_cli("plan", "--agent", str(agent_copy), "--out", str(tmp_path / "p"), "--quiet")
    refused(res, str(agent_copy / "library.npz"), "rebuild the agent")


@pytest.mark.slow  # ~15 s: one console run
def test_reproduce_refuses_a_garbage_config_json(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text("{not json")
    res = symjax_cli("reproduce", "--preset", "debug", "--out", str(out), "--stages", "collect")
    refused(res, str(out / "config.json"), "not valid JSON", "delete it")


def _damaged_train_dir(debug_run, tmp_path, damage) -> tuple[Path, Path]:
    """A copy of the debug run's trained `ours` as a train folder (with the fingerprint the train
    stage writes), one of its checkpoint files damaged."""
    from symjax.fingerprint import check, fingerprint

    cfg, root, ds, _ = debug_run
    train = tmp_path / "train"
    shutil.copytree(root / "t2" / "ours", train / "ours")
    check(train, fingerprint(cfg, ("model", "train"), ds.manifest))
    step = read_json(train / "ours" / "checkpoint.json")["step"]
    victim = _files(train / "ours" / "ckpt" / "last" / str(step))[-1]
    data = victim.read_bytes()
    if damage == "flip":
        data = data[:100] + bytes([data[100] ^ 0x80]) + data[101:]
    victim.write_bytes(data if damage == "flip" else data[: len(data) // 2])
    return train, victim


@pytest.mark.slow  # ~20 s beside the session's debug run
def test_train_refuses_a_checkpoint_with_a_flipped_byte(debug_run, tmp_path):
    cfg, root, _, _ = debug_run
    train, victim = _damaged_train_dir(debug_run, tmp_path, "flip")
    res = symjax_cli("train", "--preset", "debug", "--backend", "cpu", "--data",
                     str(root / "ds"), "--out", str(train), "--variant", "ours", "--seeds",
                     str(cfg.train.seeds[0]), "--quiet")  # fmt: skip
    refused(res, str(victim), "sha256", "run the same command again")
    assert not (train / "results.json").exists()


@pytest.mark.slow  # ~20 s beside the session's debug run
def test_cnmp_refuses_a_train_dir_with_a_truncated_checkpoint(debug_run, tmp_path):
    _, root, _, _ = debug_run
    train, victim = _damaged_train_dir(debug_run, tmp_path, "truncate")
    res = symjax_cli("cnmp", "--preset", "debug", "--backend", "cpu", "--data", str(root / "ds"),
                     "--train-dir", str(train), "--out", str(tmp_path / "plan"),
                     "--quiet")  # fmt: skip
    refused(res, str(victim), "sha256")


def test_atomic_writes_get_the_mode_a_plain_open_gives(tmp_path):
    from symjax.io import write_json

    plain = tmp_path / "plain.json"
    plain.write_text("{}")
    written = write_json(tmp_path / "atomic.json", {"a": 1})
    assert written.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777


def test_a_stage_output_edited_is_refused_and_one_deleted_is_made_again(
    debug_cfg, tmp_path, monkeypatch
):
    from symjax.io import DamagedFile, write_json, write_jsonl
    from symjax.stages import outputs
    from symjax.stages import reproduce as rp
    from symjax.stages.registry import Stage
    from symjax.stages.run import Run

    calls = []

    def tasks(run):
        calls.append(len(calls))
        write_json(run.out / "plan" / "results.json", {"call": len(calls)})
        write_jsonl(run.out / "plan" / "tests.jsonl", [{"test": 0}])
        return {}

    monkeypatch.setitem(rp.STAGES, "tasks", Stage("tasks", tasks, needs_data=False))
    run = Run.at(debug_cfg, tmp_path, progress=False)
    rp.run_stages(run, ["tasks"])
    state = json.loads((tmp_path / "stages.json").read_text())
    assert set(state["tasks"]["sha256"]) == {"plan/results.json", "plan/tests.jsonl"}
    rp.run_stages(run, ["tasks"])
    assert calls == [0]  # done, its outputs intact
    (tmp_path / "plan" / "results.json").write_text('{"call": 9}')
    with pytest.raises(DamagedFile, match=r"plan/results.json does not match .* the tasks stage"):
        rp.run_stages(run, ["tasks"])
    with pytest.raises(DamagedFile, match="delete it and run the same command again"):
        outputs.verify(tmp_path, state)
    (tmp_path / "plan" / "results.json").unlink()
    rp.run_stages(run, ["tasks"])
    assert calls == [0, 1]  # a deleted output runs its stage again
    outputs.verify(tmp_path, json.loads((tmp_path / "stages.json").read_text()))
