"""`symjax collect`: deterministic, resumable, sharded datasets whose manifest shows the
affordances."""

import dataclasses
import json

import numpy as np
import pytest

from symjax.cli import main
from symjax.data import collect as collect_mod
from symjax.data.collect import collect, shard_plan, waves
from symjax.data.dataset import DatasetError, load_dataset


@pytest.fixture(scope="module")
def small_cfg():
    from symjax.config import get_config

    cfg = get_config("debug")
    return dataclasses.replace(cfg, collect=dataclasses.replace(cfg.collect, backend="cpu"))


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory, small_cfg):
    out = tmp_path_factory.mktemp("ds")
    collect(small_cfg, out, progress=False)
    return out


def test_dataset_matches_the_design_schema(dataset_dir, small_cfg):
    ds = load_dataset(dataset_dir)
    n, T = small_cfg.collect.per_object * len(small_cfg.collect.objects), small_cfg.sim.T
    a = ds.arrays
    assert ds.n == n and ds.T == T
    assert a["depth"].shape == (n, 64, 64) and a["actions"].shape == (n, T, 7)
    assert a["effects"].shape == (n, T, 7) and a["positions"].shape == (n, T, 3)
    assert a["init_pos"].shape == (n, 3) and a["params"].shape[0] == n
    assert set(np.unique(a["object"])) == {0, 1}
    assert np.all(a["effects"][:, 0] == 0)
    np.testing.assert_allclose(a["positions"][:, 0], a["init_pos"], atol=0.01)
    assert len(np.unique(a["seed"])) == n
    m = ds.manifest
    assert m["complete"] and m["backend"] == "cpu" and m["objects"] == ["cube", "block_x"]
    assert m["counts"] == {"cube": 8, "block_x": 8}
    assert "grasp_success" in m["stats"] and "software" in m
    assert m["config"]["collect"]["per_object"] == 8


def test_collection_is_deterministic(dataset_dir, small_cfg, tmp_path):
    # the same rows, whatever the physics batch and shard split
    cfg = dataclasses.replace(small_cfg, collect=dataclasses.replace(small_cfg.collect, batch=3))
    collect(cfg, tmp_path / "again", progress=False)
    a, b = load_dataset(dataset_dir).arrays, load_dataset(tmp_path / "again").arrays
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_interrupted_collection_resumes_without_loss_or_duplicates(
    dataset_dir, small_cfg, tmp_path, monkeypatch
):
    # batch 4: two waves of one shard per object ([0, 2], then [1, 3]); the second one dies
    cfg = dataclasses.replace(small_cfg, collect=dataclasses.replace(small_cfg.collect, batch=4))
    out = tmp_path / "resume"
    real = collect_mod.run_wave
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(collect_mod, "run_wave", flaky)
    with pytest.raises(KeyboardInterrupt):
        collect(cfg, out, progress=False)
    with pytest.raises(DatasetError, match="complete"):
        load_dataset(out)
    partial = json.loads((out / "manifest.json").read_text())
    assert [s["index"] for s in partial["shards"]] == [0, 2]
    assert not list(out.glob("*.tmp*"))
    monkeypatch.setattr(collect_mod, "run_wave", real)
    collect(cfg, out, progress=False)
    a, b = load_dataset(dataset_dir).arrays, load_dataset(out).arrays
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_waves_put_every_object_in_each_physics_call():
    # (shard index, object, first row, end row): object 0 has three shards, object 1 two
    todo = [(0, 0, 0, 4), (1, 0, 4, 8), (2, 0, 8, 10), (3, 1, 0, 4), (4, 1, 4, 8)]
    assert waves(todo, 8) == [[todo[0], todo[1], todo[3], todo[4]], [todo[2]]]
    assert waves(todo, 3) == [[todo[0], todo[3]], [todo[1], todo[4]], [todo[2]]]
    assert waves(todo[3:], 100) == [todo[3:]]  # a resumed run: only what is left
    assert waves([], 8) == []


def test_resume_refuses_a_different_config(dataset_dir, small_cfg):
    cfg = dataclasses.replace(small_cfg, collect=dataclasses.replace(small_cfg.collect, seed=7))
    with pytest.raises(DatasetError, match="config"):
        collect(cfg, dataset_dir, progress=False)


def test_corrupt_shard_is_refused(dataset_dir, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(dataset_dir, bad)
    shard = sorted(bad.glob("shard-*.npz"))[1]
    raw = bytearray(shard.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    shard.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match=shard.name):
        load_dataset(bad)


def test_shards_never_mix_objects(small_cfg):
    plan = shard_plan(small_cfg)
    assert [p[0] for p in plan] == list(range(len(plan)))
    assert sum(hi - lo for *_, lo, hi in plan) == 16


def test_cli_collect_and_bad_object(tmp_path, capsys):
    rc = main(
        [
            "collect",
            "--preset",
            "debug",
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            str(tmp_path / "c"),
            "--objects",
            "cube",
            "--collect.per-object",
            "2",
        ]
    )
    assert rc == 0
    assert load_dataset(tmp_path / "c").n == 2
    assert json.loads((tmp_path / "c" / "config.json").read_text())["collect"]["per_object"] == 2
    rc = main(["collect", "--preset", "debug", "--out", str(tmp_path / "d"), "--objects", "teapot"])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown object 'teapot'" in err and "block_x" in err
    assert not (tmp_path / "d" / "manifest.json").exists()
