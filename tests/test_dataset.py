"""Dataset shards and manifest: round trip, resume, corruption, validation."""

import json
import zipfile

import numpy as np
import pytest

from symjax.data import dataset as ds
from symjax.data.dataset import DatasetError, DatasetWriter, load_dataset, load_shard, shard_name

T, K = 5, 4
OBJECTS = ["ball", "cube", "block_x"]
# the collect plan of `write`: [shard index, object, rows]; `rows(n, seed)` is of OBJECTS[seed % 3]
PLAN = [[0, "ball", 3], [1, "cube", 4]]


def base(plan=PLAN, **config) -> dict:
    return {
        "config": {"preset": "debug", "seed": 0, "sizes": (1, 2), **config},
        "backend": "cpu",
        "objects": OBJECTS,
        "plan": plan,
        "T": T,
        "K": K,
        "software": {"numpy": np.__version__},
    }


def rows(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    f32 = lambda *s: rng.normal(size=s).astype(np.float32)  # noqa: E731
    return {
        "depth": f32(n, 64, 64),
        "actions": f32(n, T, 7),
        "effects": f32(n, T, 7),
        "positions": f32(n, T, 3),
        "init_pos": f32(n, 3),
        "object": np.full(n, seed % len(OBJECTS), np.int32),
        "primitive": rng.integers(0, 3, n).astype(np.int32),
        "params": f32(n, K),
        "seed": rng.integers(0, 2**40, n).astype(np.int64),
    }


def write(tmp_path, finalize: bool = True, plan=PLAN) -> list[dict[str, np.ndarray]]:
    w = DatasetWriter(tmp_path, base(plan))
    shards = [rows(3, 0), rows(4, 1)]
    for i, a in enumerate(shards):
        w.write_shard(i, a)
    if finalize:
        w.finalize({"counts": {"ball": np.int64(2)}})
    return shards


def test_round_trip(tmp_path):
    shards = write(tmp_path)
    d = load_dataset(tmp_path)
    assert d.n == 7 and d.T == T and d.objects == OBJECTS
    for name, (dtype, _) in ds.ARRAY_SPECS.items():
        assert d.arrays[name].dtype == np.dtype(dtype)
        np.testing.assert_array_equal(d.arrays[name], np.concatenate([s[name] for s in shards]))
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert m == d.manifest
    assert m["complete"] is True and m["schema_version"] == 1 and m["counts"] == {"ball": 2}
    assert [e["file"] for e in m["shards"]] == ["shard-00000.npz", "shard-00001.npz"]
    assert [e["rows"] for e in m["shards"]] == [3, 4]


def test_shards_sorted_and_float64_cast(tmp_path):
    w = DatasetWriter(tmp_path, base([[0, "cube", 2], [2, "ball", 2]]))
    a = rows(2, 3)
    a["depth"] = a["depth"].astype(np.float64)
    a["object"] = a["object"].astype(np.int64)
    w.write_shard(2, a)
    w.write_shard(0, rows(2, 4))
    assert [e["index"] for e in w.manifest["shards"]] == [0, 2]
    d = load_dataset(tmp_path, require_complete=False)
    assert d.arrays["depth"].dtype == np.float32
    np.testing.assert_array_equal(d.arrays["object"][2:], a["object"])


def test_resume_keeps_done_shards(tmp_path):
    plan = [*PLAN, [2, "block_x", 2]]
    write(tmp_path, finalize=False, plan=plan)
    before = (tmp_path / shard_name(0)).read_bytes()
    w = DatasetWriter(tmp_path, base(plan))
    assert w.done() == {0, 1}
    assert (tmp_path / shard_name(0)).read_bytes() == before
    w.write_shard(2, rows(2, 5))
    w.finalize({})
    assert load_dataset(tmp_path).n == 9


def test_done_ignores_missing_file(tmp_path):
    write(tmp_path, finalize=False)
    (tmp_path / shard_name(1)).unlink()
    assert DatasetWriter(tmp_path, base()).done() == {0}


def test_different_config_refused(tmp_path):
    write(tmp_path)
    with pytest.raises(DatasetError, match="config"):
        DatasetWriter(tmp_path, base(seed=1))
    other = base()
    other["T"] = 6
    with pytest.raises(DatasetError, match="'T'"):
        DatasetWriter(tmp_path, other)
    # a dataset of other tool paths (no version recorded: those before versions were)
    with pytest.raises(DatasetError, match="'primitives' differs .existing None, new 2"):
        DatasetWriter(tmp_path, base() | {"primitives": 2})


def test_stray_temp_file_removed(tmp_path):
    write(tmp_path, finalize=False)
    stray = tmp_path / "shard-00002.npz.abc123.tmp"
    stray.write_bytes(b"half a shard")
    DatasetWriter(tmp_path, base())
    assert not stray.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".symjax.lock",  # the writer's (symjax.lock)
        "manifest.json",
        "shard-00000.npz",
        "shard-00001.npz",
    ]


@pytest.mark.parametrize("damage", ["overwrite", "truncate"])
def test_corrupt_shard(tmp_path, damage):
    write(tmp_path)
    f = tmp_path / shard_name(1)
    data = bytearray(f.read_bytes())
    if damage == "overwrite":
        data[len(data) // 2 : len(data) // 2 + 64] = b"\x00" * 64
    else:
        data = data[: len(data) // 2]
    f.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=shard_name(1)):
        load_dataset(tmp_path)
    # Without hashes the damage still surfaces as a DatasetError, never a zipfile/zlib error.
    with pytest.raises(DatasetError, match=shard_name(1)):
        load_dataset(tmp_path, verify=False)


def test_hash_mismatch(tmp_path):
    write(tmp_path)
    m = json.loads((tmp_path / "manifest.json").read_text())
    m["shards"][0]["sha256"] = "0" * 64
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=f"{shard_name(0)}.*sha256"):
        load_dataset(tmp_path)
    assert load_dataset(tmp_path, verify=False).n == 7


def test_missing_listed_shard(tmp_path):
    write(tmp_path)
    (tmp_path / shard_name(0)).unlink()
    with pytest.raises(DatasetError, match=shard_name(0)):
        load_dataset(tmp_path)


@pytest.mark.parametrize(
    "name, change",
    [
        ("actions", lambda a: a[:, :4]),  # wrong T
        ("params", lambda a: a[:, :3]),  # wrong K
        ("depth", lambda a: a[:, :32]),
        ("init_pos", lambda a: a[:2]),  # row count differs
        ("effects", lambda a: np.where(a > 1, np.nan, a)),
        ("positions", lambda a: np.full_like(a, np.inf)),
        ("primitive", lambda a: a.astype(np.float32)),
        ("object", lambda a: a.astype(np.int64) + 2**40),
    ],
)
def test_write_shard_rejects_bad_array(tmp_path, name, change):
    w = DatasetWriter(tmp_path, base())
    a = rows(3, 0)
    a[name] = change(a[name])
    with pytest.raises(DatasetError, match=f"'{name}'"):
        w.write_shard(0, a)
    assert w.done() == set() and not list(tmp_path.glob("shard-*"))


def test_write_shard_rejects_missing_and_extra(tmp_path):
    w = DatasetWriter(tmp_path, base())
    a = rows(3, 0)
    del a["seed"]
    with pytest.raises(DatasetError, match="seed"):
        w.write_shard(0, a)
    a = rows(3, 0)
    a["label"] = np.zeros(3)
    with pytest.raises(DatasetError, match="label"):
        w.write_shard(0, a)


def test_incomplete_refused(tmp_path):
    write(tmp_path, finalize=False)
    with pytest.raises(DatasetError, match="incomplete"):
        load_dataset(tmp_path)
    assert load_dataset(tmp_path, require_complete=False).n == 7


def test_object_index_out_of_range(tmp_path):
    write(tmp_path)
    m = json.loads((tmp_path / "manifest.json").read_text())
    m["objects"], m["plan"] = ["ball"], [[0, "ball", 3], [1, "ball", 4]]
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="'object'"):
        load_dataset(tmp_path)


def test_pickle_never_used(tmp_path):
    a = rows(2, 0)
    a["seed"] = np.array([{"evil": 1}, None], dtype=object)
    f = tmp_path / "shard-00000.npz"
    np.savez(f, **a)  # allow_pickle on save stores the object array as a pickle
    with zipfile.ZipFile(f) as z:
        assert "seed.npy" in z.namelist()
    with pytest.raises(DatasetError, match=shard_name(0)):
        load_shard(f)


def test_read_manifest_errors(tmp_path):
    with pytest.raises(DatasetError, match="no manifest"):
        ds.read_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="JSON"):
        ds.read_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"schema_version": 2, "shards": []}))
    with pytest.raises(DatasetError, match="schema_version"):
        load_dataset(tmp_path)
