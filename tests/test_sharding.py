"""Batches split over a 1-D mesh of 4 fake CPU devices give what one device gives (physics and
training), in a subprocess because XLA_FLAGS must precede the import of jax; clear errors."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symjax.sharding import DeviceError, make_mesh, pad_batch

N = 4
WORKER = Path(__file__).with_name("sharded_worker.py")
# reduction order differs across devices (gradient all-reduce, per-shard codegen): float32 noise
TOL = 1e-5


def _env() -> dict:
    flags = os.environ.get("XLA_FLAGS", "")
    return {
        **os.environ,
        "XLA_FLAGS": f"{flags} --xla_force_host_platform_device_count={N}".strip(),
        "JAX_PLATFORMS": "cpu",
    }


def _run(args: list[str], timeout: int) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, *args], env=_env(), capture_output=True, text=True, timeout=timeout
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def _worker(job: str, out: Path, *extra: str, timeout: int = 600) -> dict:
    _run([str(WORKER), job, str(out), str(N), *extra], timeout)
    with np.load(out) as f:
        return dict(f)


def _assert_same(res: dict, prefix: str, atol: float = TOL) -> None:
    keys = sorted(k[: -len("_1")] for k in res if k.startswith(prefix) and k.endswith("_1"))
    assert keys, prefix
    for k in keys:
        np.testing.assert_allclose(res[f"{k}_{N}"], res[f"{k}_1"], atol=atol, rtol=0, err_msg=k)


@pytest.fixture(scope="module")
def fast(tmp_path_factory) -> dict:
    return _worker("fast", tmp_path_factory.mktemp("sharded") / "fast.npz")


@pytest.mark.slow  # both share a ~40 s sharded worker (8 fake devices)
def test_mjx_batch_split_over_devices_equals_one_device(fast):
    assert fast["mjx_sensordata_1"].shape == (5, 6, 3)  # 5 rows: padded to 8, un-padded again
    _assert_same(fast, "mjx_")


@pytest.mark.slow  # both share a ~40 s sharded worker (8 fake devices)
def test_cnmp_training_split_over_devices_equals_one_device(fast):
    assert fast[f"cnmp_replicated_{N}"]  # parameters stay whole on every device
    assert fast["cnmp_loss_1"].shape == (2,)  # 2 debug epochs of 6 steps
    _assert_same(fast, "cnmp_")


def test_padding_round_trip():
    tree = {"a": np.arange(5.0), "b": np.ones((5, 2))}
    padded, n = pad_batch(tree, 4)
    assert n == 5 and padded["a"].shape == (8,) and padded["b"].shape == (8, 2)
    np.testing.assert_array_equal(padded["a"][5:], [4.0, 4.0, 4.0])  # valid rows, not zeros
    np.testing.assert_array_equal(padded["a"][:n], tree["a"])
    assert pad_batch(tree, 5)[0] is tree


def test_more_devices_than_visible_fail_clearly(tmp_path, capsys):
    import jax

    assert make_mesh(None).size == jax.device_count() and make_mesh(1).size == 1
    with pytest.raises(DeviceError, match="more JAX devices than are visible"):
        make_mesh(jax.device_count() + 1)
    with pytest.raises(DeviceError, match="at least 1"):
        make_mesh(0)
    from symjax.cli import main

    argv = ["collect", "--preset", "debug", "--backend", "mjx", "--objects", "cube", "--quiet"]
    assert main([*argv, "--devices", "64", "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert "symjax collect: error: --devices 64 asks for more JAX devices" in err
    assert "xla_force_host_platform_device_count" in err


@pytest.mark.slow
@pytest.mark.parametrize("mode,batch_size", [("loop", 4), ("scan", 6)])  # 6: uneven over 4
def test_train_variant_and_cnmp_on_devices_equal_one_device(tmp_path, mode, batch_size):
    res = _worker("train", tmp_path / "train.npz", mode, str(batch_size))
    assert res["effect_loss_1"].shape == (2, 2)  # epochs x seeds (vmapped side by side)
    assert res[f"effect_replicated_{N}"] and res[f"cnmp_replicated_{N}"]
    _assert_same(res, "effect_")
    _assert_same(res, "cnmp_")


@pytest.mark.slow
def test_mjx_collection_gives_the_same_dataset_on_devices(tmp_path):
    """The sampled interactions and depth images are identical; the simulated outcomes agree as
    closely as MJX agrees with itself when only the batch size changes on one device (float
    rounding differs with the per-device shape and contacts amplify it: on these rows 6 mm for
    batch 4 vs 4 x batch 1, 4.7 mm for batch 8 (5 rows padded) vs 5 x batch 1, and 12.5 mm for
    one device vs 4 devices since batches are padded to powers of two), so they get twice
    test_mjx's MJX-vs-C position tolerance; a row out of place would be off by tens of cm."""
    from symjax.data.dataset import load_dataset

    argv = ["-m", "symjax.cli", "collect", "--preset", "debug", "--backend", "mjx", "--quiet"]
    small = ["--objects", "cube", "--collect.per-object", "5", "--collect.batch", "5"]
    small += ["--collect.shard-size", "5", "--sim.T", "10", "--sim.duration-s", "0.5"]
    for k in (1, N):
        _run([*argv, "--devices", str(k), "--out", str(tmp_path / f"d{k}"), *small], 900)
    one, many = load_dataset(tmp_path / "d1"), load_dataset(tmp_path / f"d{N}")
    assert many.manifest["devices"] == N and many.manifest["config"] == one.manifest["config"]
    a, b = one.arrays, many.arrays
    for key in ("depth", "actions", "init_pos", "object", "primitive", "params", "seed"):
        np.testing.assert_array_equal(b[key], a[key], err_msg=key)
    assert np.abs(b["positions"] - a["positions"]).max() < 0.02  # m
    assert np.abs(b["effects"][..., 3:6] - a["effects"][..., 3:6]).mean() < 2.0  # N
    assert (b["effects"][..., 6] == a["effects"][..., 6]).mean() >= 0.9  # pad contact
