"""Diffusion Policy baseline: schedule, samplers, EMA, U-Net, train step, execution, end to end."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from symjax.baselines import dp_schedule as sch
from symjax.baselines.dp_policy import DPNorm, Policy, check_dataset
from symjax.baselines.dp_tasks import n_executions, subgoals
from symjax.baselines.dp_train import build_net, make_optimizer, make_train_step
from symjax.data.dataset import Dataset, DatasetError
from symjax.data.norm import from_unit, to_unit
from symjax.train.loop import TrainingError


def test_alphas_cumprod_is_the_squaredcos_cap_v2_formula():
    n = 100
    acp = sch.alphas_cumprod(n)

    def abar(s):
        return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2

    # the product telescopes to abar((i+1)/n) / abar(0) while no beta is capped (all but the last)
    want = np.array([abar((i + 1) / n) / abar(0) for i in range(n - 1)])
    np.testing.assert_allclose(acp[:-1], want, rtol=1e-5)
    assert sch.squaredcos_cap_v2(n)[-1] == 0.999  # abar(1) = 0: the cap
    np.testing.assert_allclose(acp[-1], acp[-2] * (1 - 0.999), rtol=1e-5)
    assert np.all(np.diff(acp) < 0) and 0 < acp[-1] < acp[0] < 1


def test_inference_timesteps_leading_spacing():
    np.testing.assert_array_equal(sch.inference_timesteps(100, 4), [75, 50, 25, 0])
    np.testing.assert_array_equal(sch.inference_timesteps(100, 100), np.arange(100)[::-1])
    with pytest.raises(ValueError, match="inference steps"):
        sch.inference_timesteps(100, 0)


def test_ema_decay_and_update():
    d = [float(sch.ema_decay(s, 0.75, 0.9999)) for s in (0, 1, 2, 10)]
    assert d[0] == d[1] == 0.0  # the first two updates copy the weights (reference EMAModel)
    np.testing.assert_allclose(d[2:], [1 - 2**-0.75, 1 - 10**-0.75], rtol=1e-6)
    assert float(sch.ema_decay(10**9, 0.75, 0.9999)) == pytest.approx(0.9999)
    ema = sch.ema_update({"w": jnp.array([1.0, 2.0])}, {"w": jnp.array([3.0, 0.0])}, 0.25)
    np.testing.assert_allclose(ema["w"], [0.25 * 1 + 0.75 * 3, 0.25 * 2])


@pytest.mark.parametrize("sampler,steps", [("ddim", 10), ("ddpm", 100), ("ddpm", 20)])
def test_samplers_recover_x0_from_the_true_noise(sampler, steps):
    """With an oracle that predicts the true noise of a known x_0, every sampler ends at x_0."""
    acp = jnp.asarray(sch.alphas_cumprod(100))
    x0 = jnp.linspace(-0.9, 0.9, 2 * 5 * 3).reshape(2, 5, 3)

    def oracle(x, t):
        a = acp[t][:, None, None]
        return (x - jnp.sqrt(a) * x0) / jnp.sqrt(1 - a)

    ts = sch.inference_timesteps(100, steps)
    out = jax.jit(lambda k: sch.sample(oracle, k, x0.shape, acp, ts, sampler))(jax.random.key(0))
    np.testing.assert_allclose(out, x0, atol=1e-4)


@pytest.fixture(scope="module")
def debug_net(debug_cfg):
    """(graphdef, params, rest) of the debug-preset network, built once (init compiles per
    parameter shape, the slowest part of these tests on a CPU)."""
    return nnx.split(build_net(debug_cfg), nnx.Param, ...)


def test_unet_odd_horizon_and_film_conditioning(debug_cfg, debug_net):
    graphdef, params, rest = debug_net

    @jax.jit
    def unet(x, t, cond):
        return nnx.merge(graphdef, params, rest).unet(x, t, cond)

    G = debug_cfg.dp.image_embed_dim + 6  # image feature + [p_0, goal]
    x, t = jnp.ones((2, 13, 7)), jnp.array([3, 3])  # 13: not a multiple of 2^(levels - 1)
    out = unet(x, t, jnp.stack([jnp.zeros(G), jnp.ones(G)]))
    assert out.shape == (2, 13, 7) and np.isfinite(out).all()
    assert float(jnp.abs(out[0] - out[1]).max()) > 1e-4  # the global condition reaches the output


def test_train_step_lowers_the_loss_on_a_fixed_batch(debug_cfg, debug_net):
    c = dataclasses.replace(debug_cfg.dp, lr=3e-3, warmup_steps=0)
    graphdef, params, rest = debug_net
    tx = make_optimizer(c, 1000)
    state = {"params": params, "opt_state": tx.init(params),
             "ema": jax.tree.map(jnp.copy, params), "step": jnp.zeros((), jnp.int32)}  # fmt: skip
    rng = np.random.default_rng(0)
    data = {
        "depth": jnp.asarray(rng.normal(size=(4, 64, 64)), jnp.float32),
        "actions": jnp.asarray(np.tanh(rng.normal(size=(4, 50, 7))), jnp.float32),
        "lowdim": jnp.asarray(rng.uniform(-1, 1, (4, 6)), jnp.float32),
    }
    step = jax.jit(make_train_step(graphdef, tx, c))
    idx, key = jnp.arange(4), jax.random.key(0)  # one key: the same noise, a fixed objective
    losses = []
    for _ in range(30):
        state, loss = step(state, rest, data, idx, key)
        losses.append(float(loss))
    assert np.isfinite(losses).all() and losses[-1] < 0.7 * losses[0]
    assert int(state["step"]) == 30
    moved = jax.tree.leaves(jax.tree.map(lambda e, p: jnp.abs(e - p).max(), state["ema"], params))
    assert max(float(m) for m in moved) > 0  # the EMA weights followed the training


def _policy(cfg, net, sampler, steps):
    c = dataclasses.replace(cfg.dp, sampler=sampler, inference_steps=steps)
    graphdef, params, rest = net
    lo = np.array([2.0, -2.0, 1.5, -2.5, -1.8, 0.5, 0.0], np.float32)
    hi = np.array([3.5, -1.0, 2.5, -1.0, -1.2, 2.5, 0.055], np.float32)
    norm = DPNorm(lo, hi, np.array([0.4, -0.3, 0.0]), np.array([0.9, 0.3, 0.1]), 0.45, 0.03)
    return Policy(graphdef, params, rest, norm, c, cfg.sim.T)


@pytest.mark.parametrize("sampler,steps", [("ddpm", 100), ("ddim", 4)])
def test_sampling_gives_finite_trajectories_within_limits(debug_cfg, debug_net, sampler, steps):
    from symjax.sim.scene import build_scene

    policy = _policy(debug_cfg, debug_net, sampler, steps)
    B = 3
    depth = np.full((B, 64, 64), 0.45, np.float32)
    p0, goal = np.tile([0.65, 0.0, 0.03], (B, 1)), np.tile([0.8, 0.1, 0.03], (B, 1))
    ctrl_range = build_scene("cube").m.actuator_ctrlrange[:7]
    traj = policy.sample(depth, p0, goal, jax.random.key(1), ctrl_range)
    assert traj.shape == (B, debug_cfg.sim.T, 7) and np.isfinite(traj).all()
    assert np.all(traj >= policy.norm.action_min - 1e-6) and np.all(
        traj <= policy.norm.action_max + 1e-6
    )
    assert np.all(traj >= ctrl_range[:, 0]) and np.all(traj <= ctrl_range[:, 1])


def test_normalisation_round_trip_and_constant_channels():
    x = np.array([[0.0, 5.0], [2.0, 5.0], [1.0, 5.0]], np.float32)
    lo, hi = x.min(0), x.max(0)
    floor = np.array([1e-3, 1e-3])
    u = to_unit(x, lo, hi, floor)
    np.testing.assert_allclose(u[:, 0], [-1, 1, 0])
    np.testing.assert_allclose(u[:, 1], 0)
    np.testing.assert_allclose(from_unit(u, lo, hi, floor), x, atol=1e-6)
    # a channel narrower than its floor: a value just off the data stays near 0, not far out
    narrow = to_unit(np.array([5.0 + 4e-6]), np.array([5.0]), np.array([5.0 + 3e-9]), 1e-3)
    assert abs(float(narrow[0])) < 0.01


def test_dataset_missing_arrays_is_refused():
    with pytest.raises(DatasetError, match="lacks array.*positions"):
        check_dataset(Dataset({}, {"depth": np.zeros((1, 64, 64)), "actions": np.zeros((1, 5, 7)),
                                   "init_pos": np.zeros((1, 3))}))  # fmt: skip


def test_execution_count_and_intermediate_goals():
    start = np.zeros((4, 3))
    goal = np.array([[0.1, 0, 0], [0.2, 0, 0], [0.0, 0.3, 0], [1.0, 0, 0]])
    np.testing.assert_array_equal(n_executions(start, goal, 0.2, 4), [1, 1, 2, 4])
    p = np.array([[0.0, 0.0, 0.03], [0.0, 0.0, 0.03]])
    g = np.array([[0.3, 0.0, 0.03], [0.3, 0.0, 0.10]])
    np.testing.assert_allclose(subgoals(p, g, np.array([3, 1])), [[0.1, 0, 0.03], [0.3, 0, 0.1]])


class _HomePolicy:
    """Stands in for a trained policy: every sample is the home pose held for T points."""

    def __init__(self, T):
        self.T, self.calls = T, []

    def sample(self, depth, p0, goal, key, ctrl_range=None):
        from symjax.sim.scene import HOME_CTRL

        self.calls.append((depth.shape, np.array(p0), np.array(goal)))
        return np.broadcast_to(HOME_CTRL, (len(p0), self.T, 7)).copy()


def test_task_execution_batches_tests_and_conditions_each_leg(debug_cfg):
    from symjax.baselines.dp_tasks import run_dp_task

    policy = _HomePolicy(debug_cfg.sim.T)
    r = run_dp_task(debug_cfg, 1, "cube", policy, 2, seed=0, backend="cpu")
    tests = r["tests"]
    n = n_executions(np.c_[tests.start, tests.goal[:, 2]], tests.goal, 0.2, 4)
    np.testing.assert_array_equal(r["executions"], n)
    assert len(policy.calls) == n.max() and policy.calls[0][0] == (2, 64, 64)
    # the arm never touches the object: it stays at the start, the error is the distance
    final = np.stack([ep.final for ep in r["episodes"]])
    np.testing.assert_allclose(final[:, :2], tests.start, atol=2e-3)
    want = 100 * np.linalg.norm(tests.goal[:, :2] - tests.start, axis=1)
    np.testing.assert_allclose(r["errors_cm"], want, atol=0.3)
    first_goal = policy.calls[0][2]
    np.testing.assert_allclose(
        first_goal[:, :2], tests.start + (tests.goal[:, :2] - tests.start) / n[:, None], atol=2e-3
    )
    assert [len(ep.positions) for ep in r["episodes"]] == list(n + 1)


@pytest.fixture(scope="module")
def ds_dir(tmp_path_factory, debug_cfg):
    from symjax.data.collect import collect

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    out = tmp_path_factory.mktemp("ds")
    collect(cfg, out, progress=False)
    return out


@pytest.mark.slow
def test_baseline_dp_end_to_end_and_resume(ds_dir, tmp_path, capsys):
    """`symjax baseline dp` on the debug preset: results schema, checkpoint, log; a second run
    loads the finished policy instead of training again."""
    from symjax.cli import main

    args = ["baseline", "dp", "--preset", "debug", "--backend", "cpu", "--quiet",
            "--data", str(ds_dir), "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    e = res["task1_error_cm"]["cube"]["diffusion_policy"]
    s = res["task2_success_pct"]["cube"]["diffusion_policy"]
    assert e["mean"] >= 0 and len(e["runs"]) == 1 and 0 <= s["mean"] <= 100
    lines = (tmp_path / "dp" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [1, 2]
    assert (tmp_path / "dp" / "norm.json").exists() and (tmp_path / "dp" / "ckpt").exists()
    assert main(args) == 0  # resumes: nothing left to train, same log
    assert len((tmp_path / "dp" / "metrics.jsonl").read_text().splitlines()) == 2
    assert "diffusion_policy" in capsys.readouterr().out


def test_config_dp_section_round_trips_and_overrides():
    from symjax.cli import build_parser, resolve_config
    from symjax.config import PRESETS, from_dict, get_config

    for name in PRESETS:
        cfg = get_config(name)
        assert from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert get_config("paper").dp.down_dims == (512, 1024, 2048)  # the reference U-Net
    args, rest = build_parser().parse_known_args(
        ["baseline", "dp", "--preset", "debug", "--data", "d", "--dp.sampler", "ddpm",
         "--objects", "torus"]
    )  # fmt: skip
    cfg = resolve_config(args, rest)
    assert cfg.dp.sampler == "ddpm" and args.task_objects == ["torus"]
    assert cfg.collect.objects == get_config("debug").collect.objects


@pytest.mark.slow
def test_interrupted_training_resumes_to_the_same_weights(ds_dir, debug_cfg, tmp_path):
    from symjax.baselines.dp_train import train_dp
    from symjax.data.dataset import load_dataset

    ds = load_dataset(ds_dir)
    full = train_dp(debug_cfg, ds, tmp_path / "full", progress=False)
    train_dp(debug_cfg, ds, tmp_path / "cut", progress=False, stop_after=1)
    resumed = train_dp(debug_cfg, ds, tmp_path / "cut", progress=False)
    for a, b in zip(jax.tree.leaves(full.params), jax.tree.leaves(resumed.params), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    lines = (tmp_path / "cut" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [1, 2]
    other = dataclasses.replace(debug_cfg, dp=dataclasses.replace(debug_cfg.dp, epochs=3))
    with pytest.raises(TrainingError, match="another dp config"):
        train_dp(other, ds, tmp_path / "cut", progress=False)
