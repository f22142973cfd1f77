"""Diffusion Policy with low-dimensional observations: windows, network, sampling, config, CLI."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from symjax.baselines.dp_policy import DPNorm, Policy, dp_arrays
from symjax.baselines.dp_train import build_net, make_optimizer, make_train_step, param_counts
from symjax.baselines.dp_windows import gather_windows, lowdim_size, obs_lowdim, window_indices
from symjax.data.dataset import Dataset
from symjax.sim.scene import HOME_CTRL


@pytest.fixture(scope="module")
def lowdim_cfg(debug_cfg):
    return dataclasses.replace(debug_cfg, dp=dataclasses.replace(debug_cfg.dp, obs="lowdim"))


@pytest.fixture(scope="module")
def lowdim_net(lowdim_cfg):
    return nnx.split(build_net(lowdim_cfg), nnx.Param, ...)


def test_obs_lowdim_lays_out_positions_commands_and_goal():
    B, n = 2, 3
    pos = np.arange(B * n * 3, dtype=np.float32).reshape(B, n, 3)
    cmd = 100 + np.arange(B * n * 7, dtype=np.float32).reshape(B, n, 7)
    goal = -np.arange(B * 3, dtype=np.float32).reshape(B, 3)
    low = obs_lowdim(pos, cmd, goal)
    assert low.shape == (B, lowdim_size(n)) == (B, 33)
    np.testing.assert_array_equal(low[:, :9], pos.reshape(B, 9))  # oldest step first
    np.testing.assert_array_equal(low[:, 9:30], cmd.reshape(B, 21))
    np.testing.assert_array_equal(low[:, 30:], goal)


def test_lowdim_windows_carry_no_image():
    rng = np.random.default_rng(0)
    N, T = 3, 6
    ds = Dataset(
        {},
        {
            "depth": rng.normal(0.45, 0.01, (N, 64, 64)).astype(np.float32),
            "actions": rng.normal(size=(N, T, 7)).astype(np.float32),
            "positions": rng.uniform(0.3, 0.9, (N, T, 3)).astype(np.float32),
        },
    )
    norm = DPNorm.fit(ds, np.arange(N))
    full, low = dp_arrays(ds, np.arange(N), norm), dp_arrays(ds, np.arange(N), norm, False)
    assert "depth" in full and "depth" not in low
    obs, act = window_indices(T, 2, 4)
    rows, ks = np.array([2, 0]), np.array([0, 5])
    a, b = (gather_windows(d, rows, ks, obs, act) for d in (full, low))
    assert set(b) == {"lowdim", "actions"} and b["lowdim"].shape == (2, lowdim_size(2))
    np.testing.assert_array_equal(a["lowdim"], b["lowdim"])  # the same state as the image policy's
    np.testing.assert_array_equal(a["actions"], b["actions"])


def test_lowdim_net_has_no_encoder_and_conditions_on_the_state(lowdim_cfg, lowdim_net):
    graphdef, params, rest = lowdim_net
    counts = param_counts(params)
    assert counts["encoder"] == 0 and counts["total"] == counts["unet"] > 0
    model = nnx.merge(graphdef, params, rest)
    L = lowdim_size(lowdim_cfg.dp.n_obs_steps)
    cond = jnp.ones((2, L))
    assert model.condition(None, cond).shape == (2, L)
    out = model(jnp.ones((2, lowdim_cfg.dp.horizon, 7)), jnp.array([3, 3]), cond.at[0].set(0))
    assert out.shape == (2, lowdim_cfg.dp.horizon, 7)
    assert float(jnp.abs(out[0] - out[1]).max()) > 1e-4  # the state reaches the output


def test_lowdim_train_step_and_sampling_need_no_depth(lowdim_cfg, lowdim_net):
    from symjax.sim.scene import build_scene

    c = dataclasses.replace(lowdim_cfg.dp, lr=3e-3, warmup_steps=0)
    graphdef, params, rest = lowdim_net
    rng, N, T = np.random.default_rng(0), 4, 12
    data = {
        "actions": jnp.asarray(np.tanh(rng.normal(size=(N, T, 7))), jnp.float32),
        "positions": jnp.asarray(rng.uniform(-1, 1, (N, T, 3)), jnp.float32),
        "goal": jnp.asarray(rng.uniform(-1, 1, (N, 3)), jnp.float32),
    }
    tx = make_optimizer(c, 100)
    state = {"params": params, "opt_state": tx.init(params),
             "ema": jax.tree.map(jnp.copy, params), "step": jnp.zeros((), jnp.int32)}  # fmt: skip
    step = jax.jit(make_train_step(graphdef, tx, c, T))
    ids, key = jnp.array([0, T + 5, 2 * T + 11, 3 * T + 3]), jax.random.key(0)
    losses = []
    for _ in range(20):
        state, loss = step(state, rest, data, ids, key)
        losses.append(float(loss))
    assert np.isfinite(losses).all() and losses[-1] < losses[0]
    lo = np.array([2.0, -2.0, 1.5, -2.5, -1.8, 0.5, 0.0], np.float32)
    hi = np.array([3.5, -1.0, 2.5, -1.0, -1.2, 2.5, 0.055], np.float32)
    norm = DPNorm(lo, hi, np.array([0.4, -0.3, 0.0]), np.array([0.9, 0.3, 0.1]), 0.45, 0.03)
    policy = Policy(graphdef, state["ema"], rest, norm, c)
    B = 3
    pos, cmd = np.tile([0.65, 0.0, 0.03], (B, 2, 1)), np.tile(HOME_CTRL, (B, 2, 1))
    goal = np.tile([0.8, 0.1, 0.03], (B, 1))
    ctrl_range = build_scene("cube").m.actuator_ctrlrange[:7]
    traj = policy.sample(None, pos, cmd, goal, jax.random.key(1), ctrl_range)
    assert traj.shape == (B, c.horizon, 7) and np.isfinite(traj).all()
    assert np.all(traj >= ctrl_range[:, 0]) and np.all(traj <= ctrl_range[:, 1])


def _console(*args, cwd):
    """Runs the installed `symjax` console script (this checkout first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]), JAX_PLATFORMS="cpu")
    exe = Path(sys.executable).with_name("symjax")
    return subprocess.run([str(exe), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600)  # fmt: skip


def test_a_bad_dp_obs_is_refused_in_one_line(tmp_path):
    r = _console("baseline", "dp", "--preset", "debug", "--data", str(tmp_path), "--out",
                 str(tmp_path / "o"), "--dp.obs", "pixels", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "symjax baseline: error: dp.obs must be one of image, lowdim, got 'pixels'"
    ]
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # ~60 s with its dataset on a loaded 2-core CPU
def test_console_baseline_dp_lowdim_debug_end_to_end(tmp_path):
    """`symjax baseline dp --dp.obs lowdim` after the image policy into the same folder: its
    own method key and folder, the image policy's rows kept."""
    data, out = tmp_path / "ds", tmp_path / "out"
    r = _console("collect", "--preset", "debug", "--out", str(data), "--backend", "cpu",
                 cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    common = ["baseline", "dp", "--preset", "debug", "--backend", "cpu", "--quiet",
              "--data", str(data), "--out", str(out)]  # fmt: skip
    r = _console(*common, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    r = _console(*common, "--dp.obs", "lowdim", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "dp_lowdim: task 1" in r.stdout
    res = json.loads((out / "results.json").read_text())
    assert set(res["task1_error_cm"]["cube"]) == {"diffusion_policy", "dp_lowdim"}
    assert res["dp_lowdim"]["obs"] == "lowdim" and res["diffusion_policy"]["obs"] == "image"
    assert res["dp_lowdim"]["training"]["parameters"]["encoder"] == 0
    assert res["dp_lowdim"]["training"]["learning_curve"] == "dp_lowdim_learning_curve.png"
    t1 = res["per_test"]["task1"]["cube"]["dp_lowdim"]
    assert np.shape(t1) == (1, 2) and all(0 <= x < 200 for x in np.ravel(t1))
    assert (out / "dp_lowdim" / "ckpt").exists() and (out / "dp" / "ckpt").exists()
    methods = {json.loads(x)["method"] for x in (out / "tests.jsonl").read_text().splitlines()}
    assert methods == {"diffusion_policy", "dp_lowdim"}


def test_report_rows_name_both_policies_and_the_low_dim_p_values():
    from symjax.stages.report import _task_pvalues
    from symjax.stages.report_tables import planning_table

    per_test = {
        "task1": {"cube": {"ours": [[1.0, 2.0, 3.0]], "dp_lowdim": [[20.0, 25.0, 31.0]]}},
        "task2": {"cube": {"ours": [[True, True, False]], "dp_lowdim": [[False] * 3]}},
    }
    assert _task_pvalues(per_test) == {}  # no image-policy rows
    pv = _task_pvalues(per_test, "dp_lowdim")
    assert set(pv) == {"task1", "task2"} and 0 < pv["task1"]["cube"] < 0.05

    def row(mean):
        return {"mean": mean, "std": 0.0, "runs": [mean]}

    res = {
        "task1_error_cm": {"cube": {"diffusion_policy": row(31.0), "dp_lowdim": row(25.3)}},
        "task2_success_pct": {"cube": {"diffusion_policy": row(0.0), "dp_lowdim": row(0.0)}},
        "dp_lowdim_pvalues": {"task1": {"cube": 0.0123}},
    }
    md = "\n".join(planning_table("Table II", res, ["cube"]))
    assert "| cube | Diffusion Policy (image) | 31.00 (1 run) | 5.09 |" in md
    # the paper's numbers are the image policy's; the p is the low-dim policy's own
    assert "|  | Diffusion Policy (low-dim) | 25.30 (1 run) | — | 0.0123 |" in md


def test_a_run_recorded_before_dp_obs_existed_is_the_image_policy(debug_cfg, tmp_path):
    from symjax.baselines.dp_train import _check_resumable
    from symjax.fingerprint import FingerprintError, check, fingerprint
    from symjax.train.shell import TrainingError

    fp = fingerprint(debug_cfg, ("dp",), {})
    del fp["config"]["dp"]["obs"]  # as written before the field was added
    (tmp_path / "fingerprint.json").write_text(json.dumps(fp))
    old = debug_cfg.to_dict()
    del old["dp"]["obs"]
    (tmp_path / "config.json").write_text(json.dumps(old))
    (tmp_path / "ckpt").mkdir()
    check(tmp_path, fingerprint(debug_cfg, ("dp",), {}), write=False)
    _check_resumable(tmp_path, debug_cfg)
    low = dataclasses.replace(debug_cfg, dp=dataclasses.replace(debug_cfg.dp, obs="lowdim"))
    with pytest.raises(FingerprintError, match="dp.obs differs \\('image' there, 'lowdim' now\\)"):
        check(tmp_path, fingerprint(low, ("dp",), {}), write=False)
    with pytest.raises(TrainingError, match="another dp config"):
        _check_resumable(tmp_path, low)
