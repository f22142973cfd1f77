"""Diffusion Policy baseline: schedule, samplers, EMA, windows, encoder, U-Net, train step,
receding-horizon execution, engine state continuation, end to end."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from symjax.baselines import dp_schedule as sch
from symjax.baselines.dp_policy import DPNorm, Policy, check_dataset, dp_arrays
from symjax.baselines.dp_tasks import n_chunks, n_executions, receding_horizon, subgoals
from symjax.baselines.dp_train import (
    build_net,
    make_eval_fn,
    make_optimizer,
    make_train_step,
    val_ids,
    window_plan,
)
from symjax.baselines.dp_windows import gather_windows, lowdim_size, window_indices
from symjax.data.dataset import Dataset, DatasetError
from symjax.data.norm import from_unit, to_unit
from symjax.models.crop import center_crop, crop_depth, random_crop
from symjax.models.resnet import ImageEncoder, ResNetGN, SpatialSoftmax
from symjax.sim.scene import HOME_CTRL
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


# ---------------------------------------------------------------------------------------------
# training windows


def test_window_indices_pad_at_both_ends():
    obs, act = window_indices(T=6, n_obs=2, horizon=4)
    assert obs.shape == (6, 2) and act.shape == (6, 4)
    np.testing.assert_array_equal(obs[0], [0, 0])  # before t = 0: the first row repeated
    np.testing.assert_array_equal(obs[3], [2, 3])  # k-1, k
    np.testing.assert_array_equal(act[0], [0, 1, 2, 3])  # the target starts at k
    np.testing.assert_array_equal(act[4], [4, 5, 5, 5])  # past t = T-1: the last row repeated
    np.testing.assert_array_equal(act[5], [5, 5, 5, 5])


def _coded_arrays(N=3, T=6):
    """Arrays whose entries name their row and time step: actions[r, t] = 100 r + t (all 7
    channels, + 0.1 j for channel j), positions[r, t] = 100 r + t + 0.5, goal[r] = 1000 + r."""
    r, t = np.meshgrid(np.arange(N), np.arange(T), indexing="ij")
    code = (100.0 * r + t)[..., None]
    return {
        "depth": np.arange(N, dtype=np.float32)[:, None, None] * np.ones((1, 8, 8), np.float32),
        "actions": (code + 0.1 * np.arange(7)).astype(np.float32),
        "positions": np.repeat(code + 0.5, 3, axis=-1).astype(np.float32),
        "goal": np.repeat(1000.0 + np.arange(N)[:, None], 3, axis=1).astype(np.float32),
    }


@pytest.mark.parametrize("xp", [np, jnp])
def test_gather_windows_takes_the_right_time_steps(xp):
    data = {k: xp.asarray(v) for k, v in _coded_arrays().items()}
    obs, act = (xp.asarray(x) for x in window_indices(6, 2, 4))
    rows, ks = xp.asarray([2, 0, 1]), xp.asarray([0, 3, 5])
    b = {k: np.asarray(v) for k, v in gather_windows(data, rows, ks, obs, act, xp).items()}
    assert b["depth"].shape == (3, 8, 8) and b["actions"].shape == (3, 4, 7)
    assert b["lowdim"].shape == (3, lowdim_size(2)) == (3, 23)
    np.testing.assert_array_equal(b["depth"][:, 0, 0], [2, 0, 1])
    # target rows k .. k+3 of the window's own interaction, padded with its last row
    np.testing.assert_allclose(b["actions"][:, :, 0], [[200, 201, 202, 203], [3, 4, 5, 5],
                                                       [105, 105, 105, 105]])  # fmt: skip
    # lowdim = [p_{k-1}, p_k, cmd_{k-1}, cmd_k, goal]
    low = b["lowdim"]
    np.testing.assert_allclose(low[:, [0, 3]], [[200.5, 200.5], [2.5, 3.5], [104.5, 105.5]])
    np.testing.assert_allclose(low[:, [6, 13]], [[200, 200], [2, 3], [104, 105]])
    np.testing.assert_allclose(low[0, 6:13] - 200, 0.1 * np.arange(7), atol=1e-5)
    np.testing.assert_allclose(low[:, 20:], [[1002] * 3, [1000] * 3, [1001] * 3])


def test_dp_arrays_goal_is_the_final_position_in_the_position_frame():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.3, 0.9, (4, 6, 3)).astype(np.float32)
    depth = rng.normal(0.45, 0.01, (4, 64, 64)).astype(np.float32)
    actions = rng.normal(size=(4, 6, 7)).astype(np.float32)
    ds = Dataset({}, {"depth": depth, "actions": actions, "positions": pos})
    norm = DPNorm.fit(ds, np.arange(4))
    a = dp_arrays(ds, np.arange(4), norm)
    assert a["positions"].min() == pytest.approx(-1) and a["positions"].max() == pytest.approx(1)
    np.testing.assert_array_equal(a["goal"], a["positions"][:, -1])
    np.testing.assert_allclose(a["goal"], norm.positions(pos[:, -1]))


def test_window_plan_covers_every_window_before_repeating():
    ids, keys = window_plan(jax.random.key(0), n_windows=10, steps=7, batch=3)
    ids = np.asarray(ids)
    assert ids.shape == (7, 3) and keys.shape == (7,)
    np.testing.assert_array_equal(np.sort(ids.reshape(-1)[:10]), np.arange(10))
    assert val_ids(10, dataclasses.replace(_dp_cfg(), val_windows=8, batch_size=3)).shape == (2, 3)


def _dp_cfg():
    from symjax.config import get_config

    return get_config("debug").dp


# ---------------------------------------------------------------------------------------------
# image encoder


def test_resnet_spatial_softmax_shapes_and_keypoint_range():
    rngs = nnx.Rngs(jax.random.key(0, impl="rbg"))  # fast to compile, as build_net
    enc = ImageEncoder((4, 8, 16), (1, 1, 1), False, num_kp=5, feature_dim=8, rngs=rngs)
    x = jax.random.normal(jax.random.key(1), (2, 58, 58))

    @nnx.jit
    def forward(enc, x):
        return enc.trunk(x[..., None]), enc.keypoints(x), enc(x)

    trunk, kp, feat = forward(enc, x)
    assert trunk.shape == (2, 8, 8, 16)  # 58 -> stem 29 -> 29 -> 15 -> 8
    assert kp.shape == (2, 5, 2) and float(jnp.abs(kp).max()) <= 1.0
    assert float(jnp.abs(kp).max()) > 0  # not all at the centre
    assert feat.shape == (2, 8) and np.isfinite(np.asarray(feat)).all()
    pooled = ResNetGN((4, 8, 16), (1, 1, 1), True, nnx.Rngs(0))
    assert jax.eval_shape(lambda x: pooled(x), x[..., None]).shape == (2, 4, 4, 16)  # max pool


def test_resnet18_widths_use_the_reference_group_norm():
    net = nnx.eval_shape(lambda: ResNetGN((64, 128, 256, 512), (2, 2, 2, 2), False, nnx.Rngs(0)))
    assert net.stem_norm.num_groups == 4 and net.layers[-1].norm2.num_groups == 32  # C // 16
    assert len(net.layers) == 8 and net.layers[2].shortcut is not None  # 4 stages x 2 blocks
    n = sum(int(np.prod(p.shape)) for p in jax.tree.leaves(nnx.state(net, nnx.Param)))
    assert 11.1e6 < n < 11.2e6  # torchvision's ResNet-18 trunk on 1 channel: 11.17M


def test_spatial_softmax_finds_a_peak_and_follows_x_along_columns():
    head = SpatialSoftmax(1, 1, nnx.Rngs(0))
    head.conv.kernel[...] = jnp.ones((1, 1, 1, 1))
    head.conv.bias[...] = jnp.zeros((1,))
    fmap = jnp.zeros((1, 4, 5, 1)).at[0, 1, 3, 0].set(50.0)  # row 1 of 4, column 3 of 5
    np.testing.assert_allclose(np.asarray(head(fmap))[0, 0], [0.5, -1 / 3], atol=1e-5)


def test_crop_is_random_in_training_and_centred_at_inference():
    x = jax.random.normal(jax.random.key(0), (3, 64, 64))
    a, b = (crop_depth(jax.random.key(k), x, 58, train=True) for k in (1, 2))
    assert a.shape == (3, 58, 58) and float(jnp.abs(a - b).max()) > 0  # other keys, other crops
    c, d = (crop_depth(jax.random.key(k), x, 58, train=False) for k in (1, 2))
    np.testing.assert_array_equal(c, d)
    np.testing.assert_array_equal(c, x[:, 3:61, 3:61])
    np.testing.assert_array_equal(center_crop(x, 58), c)
    # every crop is a window of its own image
    r = np.asarray(random_crop(jax.random.key(3), x, 58))
    for i in range(3):
        hits = [
            (y, z)
            for y in range(7)
            for z in range(7)
            if np.array_equal(np.asarray(x[i, y : y + 58, z : z + 58]), r[i])
        ]
        assert len(hits) == 1


# ---------------------------------------------------------------------------------------------
# network, train step, sampling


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

    G = debug_cfg.dp.image_embed_dim + lowdim_size(debug_cfg.dp.n_obs_steps)
    x, t = jnp.ones((2, 13, 7)), jnp.array([3, 3])  # 13: not a multiple of 2^(levels - 1)
    out = unet(x, t, jnp.stack([jnp.zeros(G), jnp.ones(G)]))
    assert out.shape == (2, 13, 7) and np.isfinite(out).all()
    assert float(jnp.abs(out[0] - out[1]).max()) > 1e-4  # the global condition reaches the output


def _window_data(rng, N=4, T=12):
    return {
        "depth": jnp.asarray(rng.normal(size=(N, 64, 64)), jnp.float32),
        "actions": jnp.asarray(np.tanh(rng.normal(size=(N, T, 7))), jnp.float32),
        "positions": jnp.asarray(rng.uniform(-1, 1, (N, T, 3)), jnp.float32),
        "goal": jnp.asarray(rng.uniform(-1, 1, (N, 3)), jnp.float32),
    }


@pytest.mark.slow  # ~19 s; test_dp_lowdim trains the same U-Net a step
def test_train_step_lowers_the_loss_on_fixed_windows(debug_cfg, debug_net):
    c = dataclasses.replace(debug_cfg.dp, lr=3e-3, warmup_steps=0)
    graphdef, params, rest = debug_net
    tx = make_optimizer(c, 1000)
    state = {"params": params, "opt_state": tx.init(params),
             "ema": jax.tree.map(jnp.copy, params), "step": jnp.zeros((), jnp.int32)}  # fmt: skip
    T = 12
    data = _window_data(np.random.default_rng(0), T=T)
    step = jax.jit(make_train_step(graphdef, tx, c, T))
    ids = jnp.array([0, T + 5, 2 * T + 11, 3 * T + 3])  # four windows, one per interaction
    key = jax.random.key(0)  # one key: the same noise and crops, a fixed objective
    losses = []
    for _ in range(30):
        state, loss = step(state, rest, data, ids, key)
        losses.append(float(loss))
    assert np.isfinite(losses).all() and losses[-1] < 0.7 * losses[0]
    assert int(state["step"]) == 30
    moved = jax.tree.leaves(jax.tree.map(lambda e, p: jnp.abs(e - p).max(), state["ema"], params))
    assert max(float(m) for m in moved) > 0  # the EMA weights followed the training
    val = jax.jit(make_eval_fn(graphdef, c, T))
    v1 = float(val(state["params"], rest, data, ids.reshape(2, 2), jax.random.key(5)))
    v2 = float(val(state["params"], rest, data, ids.reshape(2, 2), jax.random.key(5)))
    assert np.isfinite(v1) and v1 == v2  # fixed noise, centre crop: a deterministic score


def _policy(cfg, net, sampler, steps):
    c = dataclasses.replace(cfg.dp, sampler=sampler, inference_steps=steps)
    graphdef, params, rest = net
    lo = np.array([2.0, -2.0, 1.5, -2.5, -1.8, 0.5, 0.0], np.float32)
    hi = np.array([3.5, -1.0, 2.5, -1.0, -1.2, 2.5, 0.055], np.float32)
    norm = DPNorm(lo, hi, np.array([0.4, -0.3, 0.0]), np.array([0.9, 0.3, 0.1]), 0.45, 0.03)
    return Policy(graphdef, params, rest, norm, c)


@pytest.mark.parametrize("sampler,steps", [("ddpm", 100), ("ddim", 4)])
def test_sampling_gives_finite_chunks_within_limits(debug_cfg, debug_net, sampler, steps):
    from symjax.sim.scene import build_scene

    policy = _policy(debug_cfg, debug_net, sampler, steps)
    B = 3
    depth = np.full((B, 64, 64), 0.45, np.float32)
    pos = np.tile([0.65, 0.0, 0.03], (B, 2, 1))
    cmd = np.tile(HOME_CTRL, (B, 2, 1))
    goal = np.tile([0.8, 0.1, 0.03], (B, 1))
    ctrl_range = build_scene("cube").m.actuator_ctrlrange[:7]
    traj = policy.sample(depth, pos, cmd, goal, jax.random.key(1), ctrl_range)
    assert traj.shape == (B, debug_cfg.dp.horizon, 7) and np.isfinite(traj).all()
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


def test_dataset_missing_or_misshapen_arrays_are_refused():
    with pytest.raises(DatasetError, match="lacks array.*positions"):
        check_dataset(Dataset({}, {"depth": np.zeros((1, 64, 64)), "actions": np.zeros((1, 5, 7))}))
    with pytest.raises(DatasetError, match="positions must be"):
        check_dataset(Dataset({}, {"depth": np.zeros((1, 64, 64)), "actions": np.zeros((1, 5, 7)),
                                   "positions": np.zeros((1, 4, 3))}))  # fmt: skip


# ---------------------------------------------------------------------------------------------
# physics: a rollout split into runs, receding-horizon execution


@pytest.fixture(scope="module")
def cube_plans(sim_cfg):
    """The cube's scene, a CPU engine and two planned interactions (a push, an X grasp):
    qpos0 [2, nq], ctrl [2, T, 7]."""
    from conftest import pick

    from symjax.sim.backends import CpuEngine
    from symjax.sim.explore import plan_interactions, row_seeds
    from symjax.sim.primitives import PICK_X, PUSH
    from symjax.sim.scene import build_scene

    scene = build_scene("cube")
    plan = plan_interactions(scene, sim_cfg, row_seeds(0, 0, 0, 8))
    idx = [pick(plan, PUSH), pick(plan, PICK_X)]
    engine = CpuEngine(scene, sim_cfg.n_sub, nthread=2)
    yield scene, engine, plan["qpos0"][idx], plan["ctrl"][idx]
    engine.close()


# m and rad: a split rollout with the carried state follows the single run (C MuJoCo's warm start
# is estimated, symjax.sim.backends.Rollout: ~1e-9 here)
SPLIT_TOL = 1e-6


def test_cpu_engine_continues_a_rollout_split_in_two(cube_plans):
    """The push and the grasp in two runs, the second from the first's final qpos, qvel and
    solver warm start and ramping from its last command, match one run of the whole. Restarted
    at rest instead, the tool lags the whole run in the first control interval after the split:
    a position servo accelerates from zero while its target moves on, so the lag is a sizeable
    part of the distance the tool covers in that interval (10-60 % in these plans; asserted
    > 5 %, i.e. millimetres, where rounding moves it by nanometres). (The warm start matters at
    contact onsets, where MuJoCo's 10 Newton iterations stop short of convergence; how much it
    changes the outcome there is a solver detail that differs between CPUs, so it is not
    asserted. The recovered warm start is inexact there too, Rollout.qacc_warmstart: over 49
    splits of 12 interactions each, the cube stayed within 2e-7 m of one run, block_z within
    6 mm.)"""
    scene, engine, qpos0, ctrl = cube_plans
    whole = engine.run(qpos0, ctrl)
    tcp_whole = scene.sensor(whole.sensordata, "tcp_pos")
    for split in (8, 21, 25, 27, 36):  # approach, contacts and grasp, carry
        a = engine.run(qpos0, ctrl[:, :split])
        kw = {"qvel": a.qvel, "prev_ctrl": ctrl[:, split - 1]}
        b = engine.run(a.qpos, ctrl[:, split:], warmstart=a.qacc_warmstart, **kw)
        sens = np.concatenate([a.sensordata, b.sensordata], axis=1)
        np.testing.assert_allclose(b.qpos, whole.qpos, atol=SPLIT_TOL)
        np.testing.assert_allclose(b.qvel, whole.qvel, atol=100 * SPLIT_TOL)
        got, want = (scene.sensor(x, "object_pos") for x in (sens, whole.sensordata))
        np.testing.assert_allclose(got, want, atol=SPLIT_TOL)
        at_rest = engine.run(a.qpos, ctrl[:, split:])
        moved = np.linalg.norm(tcp_whole[:, split] - tcp_whole[:, split - 1], axis=-1)
        first = scene.sensor(at_rest.sensordata, "tcp_pos")[:, 0]
        lag = np.linalg.norm(first - tcp_whole[:, split], axis=-1)
        assert (moved > 1e-3).all()  # the arm is moving at every split
        assert (lag > 0.05 * moved).all(), (split, lag, moved)
    lifted = scene.sensor(whole.sensordata, "object_pos")[1, :, 2] - qpos0[1, scene.obj_qpos + 2]
    assert lifted.max() > 0.04  # the grasp lifted the cube: contacts mattered


def test_engine_rejects_misshapen_continuation_state(cube_plans):
    from symjax.sim.backends import BackendError

    _, engine, qpos0, ctrl = cube_plans
    with pytest.raises(BackendError, match=r"qvel must be \[B=2"):
        engine.run(qpos0, ctrl[:, :2], qvel=np.zeros((2, 3)))
    with pytest.raises(BackendError, match="prev_ctrl holds NaN"):
        engine.run(qpos0, ctrl[:, :2], prev_ctrl=np.full((2, 7), np.nan))
    with pytest.raises(BackendError, match=r"warmstart must be \[B=2"):
        engine.run(qpos0, ctrl[:, :2], warmstart=np.zeros((1, engine.scene.m.nv)))


class _ReplayPolicy:
    """Stands in for a trained policy: at its c-th call of an execution (the observation at
    control point k = c * n_act) it returns the reference trajectory's rows k .. k+H-1 (the last
    row past the end), as a policy that learnt the window targets exactly would. Records every
    observation it was given."""

    def __init__(self, ref, n_act, H, chunks):
        self.ref, self.n_act, self.H, self.chunks, self.calls = ref, n_act, H, chunks, []

    def sample(self, depth, pos, cmd, goal, key, ctrl_range=None):
        k = (len(self.calls) % self.chunks) * self.n_act
        self.calls.append({"depth": depth.copy(), "pos": pos.copy(), "cmd": cmd.copy()})
        T = self.ref.shape[1]
        return self.ref[:, np.minimum(k + np.arange(self.H), T - 1)].copy()


def test_receding_horizon_runs_its_chunks_and_carries_the_state(cube_plans, debug_cfg):
    scene, engine, qpos0, ctrl = cube_plans
    c, T = debug_cfg.dp, ctrl.shape[1]
    chunks = n_chunks(T, c.n_action_steps)
    assert chunks == 7  # 50 control points in chunks of 8
    policy = _ReplayPolicy(ctrl, c.n_action_steps, c.horizon, chunks)
    depth = np.random.default_rng(0).normal(size=(2, 64, 64)).astype(np.float32)
    goal = np.zeros((2, 3))
    roll, executed = receding_horizon(
        scene, engine, policy, qpos0, depth, goal, np.array([True, True]), jax.random.key(0),
        c.n_obs_steps, c.n_action_steps, chunks,
    )  # fmt: skip
    assert len(policy.calls) == chunks and executed.shape == (2, chunks * c.n_action_steps, 7)
    # executed = the reference's commands 1, 2, ... (row n_obs - 1 of each chunk is the next
    # command), held at the last one past T
    want = ctrl[:, np.minimum(np.arange(1, chunks * c.n_action_steps + 1), T - 1)]
    np.testing.assert_allclose(executed, want, atol=1e-6)
    # one uninterrupted run of the same commands from home ends in the same state
    whole = engine.run(qpos0, want, prev_ctrl=np.tile(HOME_CTRL, (2, 1)))
    np.testing.assert_allclose(roll.qpos, whole.qpos, atol=SPLIT_TOL)
    # the observations: home and the resting object before the first chunk, then the positions
    # and commands of the last two control points executed
    obj = scene.sensor(whole.sensordata, "object_pos")
    p0 = qpos0[:, scene.obj_qpos : scene.obj_qpos + 3]
    first = policy.calls[0]
    np.testing.assert_allclose(first["pos"], np.stack([p0, p0], 1), atol=1e-6)
    np.testing.assert_allclose(first["cmd"], np.tile(HOME_CTRL, (2, 2, 1)))
    for i, call in enumerate(policy.calls[1:], start=1):
        last = i * c.n_action_steps - 1  # index into `want` of the last command executed
        np.testing.assert_allclose(call["pos"], obj[:, last - 1 : last + 1], atol=1e-6)
        np.testing.assert_allclose(call["cmd"], want[:, last - 1 : last + 1], atol=1e-6)
        np.testing.assert_array_equal(call["depth"], depth)  # one image per execution
    assert obj[1, :, 2].max() > p0[1, 2] + 0.04  # replayed chunk by chunk, the grasp still lifts


class _HomePolicy:
    """Stands in for a trained policy: every chunk holds the home pose."""

    def __init__(self, H):
        self.H, self.calls = H, []

    def sample(self, depth, pos, cmd, goal, key, ctrl_range=None):
        self.calls.append((depth.shape, np.array(pos), np.array(goal)))
        return np.broadcast_to(HOME_CTRL, (len(pos), self.H, 7)).copy()


def test_execution_count_and_intermediate_goals():
    start = np.zeros((4, 3))
    goal = np.array([[0.1, 0, 0], [0.2, 0, 0], [0.0, 0.3, 0], [1.0, 0, 0]])
    np.testing.assert_array_equal(n_executions(start, goal, 0.2, 4), [1, 1, 2, 4])
    p = np.array([[0.0, 0.0, 0.03], [0.0, 0.0, 0.03]])
    g = np.array([[0.3, 0.0, 0.03], [0.3, 0.0, 0.10]])
    np.testing.assert_allclose(subgoals(p, g, np.array([3, 1])), [[0.1, 0, 0.03], [0.3, 0, 0.1]])


def test_task_execution_batches_tests_and_conditions_each_leg(debug_cfg):
    from symjax.baselines.dp_tasks import run_dp_task

    policy = _HomePolicy(debug_cfg.dp.horizon)
    r = run_dp_task(debug_cfg, 1, "cube", policy, 2, seed=0, backend="cpu")
    tests = r["tests"]
    n = n_executions(np.c_[tests.start, tests.goal[:, 2]], tests.goal, 0.2, 4)
    np.testing.assert_array_equal(r["executions"], n)
    chunks = n_chunks(debug_cfg.sim.T, debug_cfg.dp.n_action_steps)
    assert len(policy.calls) == n.max() * chunks and policy.calls[0][0] == (2, 64, 64)
    assert [ep.samples for ep in r["episodes"]] == list(n * chunks)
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


# ---------------------------------------------------------------------------------------------
# end to end


def _console(*args, cwd):
    """Runs the installed `symjax` console script (this checkout first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]), JAX_PLATFORMS="cpu")
    exe = Path(sys.executable).with_name("symjax")
    return subprocess.run([str(exe), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600)  # fmt: skip


@pytest.fixture(scope="module")
def ds_dir(tmp_path_factory):
    """A debug dataset built by `symjax collect --preset debug --backend cpu`."""
    out = tmp_path_factory.mktemp("ds")
    r = _console("collect", "--preset", "debug", "--out", str(out), "--backend", "cpu",
                 cwd=out)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return out


@pytest.mark.slow  # ~40 s with its dataset; test_env runs the policy's execution by default
def test_console_baseline_dp_debug_end_to_end(ds_dir, tmp_path):
    """`symjax baseline dp --preset debug` through the console script: results schema and
    ranges, metrics.jsonl one line per epoch, the learning curve, the checkpoint."""
    from symjax.config import get_config

    cfg = get_config("debug")
    r = _console("baseline", "dp", "--preset", "debug", "--backend", "cpu", "--quiet",
                 "--data", str(ds_dir), "--out", str(tmp_path), cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "diffusion_policy: task 1" in r.stdout
    res = json.loads((tmp_path / "results.json").read_text())
    n, runs = cfg.plan.tests_per_object, cfg.plan.runs
    e = res["task1_error_cm"]["cube"]["diffusion_policy"]
    s = res["task2_success_pct"]["cube"]["diffusion_policy"]
    assert set(e) >= {"mean", "std", "runs"} and len(e["runs"]) == runs
    assert 0 <= e["mean"] < 200 and 0 <= s["mean"] <= 100
    t1 = res["per_test"]["task1"]["cube"]["diffusion_policy"]
    t2 = res["per_test"]["task2"]["cube"]["diffusion_policy"]
    assert np.shape(t1) == np.shape(t2) == (runs, n)
    assert all(0 <= x < 200 for x in np.ravel(t1)) and {bool(x) for x in np.ravel(t2)} <= {0, 1}
    dp = res["diffusion_policy"]
    assert dp["receding_horizon"] == {"n_obs_steps": 2, "horizon": 16, "n_action_steps": 8,
                                      "chunks_per_execution": 7}  # fmt: skip
    assert all(1 <= x <= 4 for x in dp["detail"]["cube"]["task1_executions"])
    lines = [json.loads(x) for x in (tmp_path / "dp" / "metrics.jsonl").read_text().splitlines()]
    assert [x["epoch"] for x in lines] == list(range(1, cfg.dp.epochs + 1))
    assert [x["step"] for x in lines] == [cfg.dp.steps_per_epoch * (i + 1) for i in range(2)]
    for x in lines:
        assert all(
            np.isfinite(x[k]) and x[k] > 0 for k in ("train_loss", "val_loss", "val_loss_ema")
        )
    png = tmp_path / dp["training"]["learning_curve"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (
        dp["training"]["parameters"]["total"]
        == sum(dp["training"]["parameters"][k] for k in ("encoder", "unet"))
        > 0
    )
    assert (tmp_path / "dp" / "norm.json").exists() and (tmp_path / "dp" / "ckpt").exists()


@pytest.mark.slow
def test_baseline_dp_resumes_a_finished_run(ds_dir, tmp_path, capsys):
    """A second `symjax baseline dp` into the same folder loads the finished policy instead of
    training again (in-process)."""
    from symjax.cli import main

    args = ["baseline", "dp", "--preset", "debug", "--backend", "cpu", "--quiet",
            "--data", str(ds_dir), "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    lines = (tmp_path / "dp" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [1, 2]
    assert main(args) == 0  # resumes: nothing left to train, same log
    assert (tmp_path / "dp" / "metrics.jsonl").read_text().splitlines() == lines
    assert "diffusion_policy" in capsys.readouterr().out


def test_config_dp_section_round_trips_and_overrides():
    from symjax.cli import build_parser, resolve_config
    from symjax.config import PRESETS, from_dict, get_config

    for name in PRESETS:
        cfg = get_config(name)
        assert from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
        assert cfg.dp.crop_size < cfg.sim.depth_size
    paper = get_config("paper").dp
    assert paper.resnet_widths == (64, 128, 256, 512) and paper.resnet_blocks == (2, 2, 2, 2)
    assert (paper.n_obs_steps, paper.horizon, paper.n_action_steps) == (2, 16, 8)
    args, rest = build_parser().parse_known_args(
        ["baseline", "dp", "--preset", "debug", "--data", "d", "--dp.sampler", "ddpm",
         "--dp.steps-per-epoch", "7", "--objects", "torus"]
    )  # fmt: skip
    cfg = resolve_config(args, rest)
    assert cfg.dp.sampler == "ddpm" and cfg.dp.steps_per_epoch == 7
    assert args.task_objects == ["torus"]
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


@pytest.mark.slow
def test_mjx_engine_continues_a_rollout_split_in_two(cube_plans, sim_cfg):
    """The same on MJX, whose rollout returns the solver's warm start itself: two runs of 12
    control points with the carried state follow one run of 24 (float32, two compiled
    programs: within 0.1 mm); the second run started at rest does not."""
    from symjax.sim.backends import MjxEngine

    scene, _, qpos0, ctrl = cube_plans
    engine = MjxEngine(scene, sim_cfg.n_sub)
    whole = engine.run(qpos0, ctrl[:, :24])
    a = engine.run(qpos0, ctrl[:, :12])
    b = engine.run(a.qpos, ctrl[:, 12:24], qvel=a.qvel, prev_ctrl=ctrl[:, 11],
                   warmstart=a.qacc_warmstart)  # fmt: skip
    np.testing.assert_allclose(b.qpos, whole.qpos, atol=1e-4)
    at_rest = engine.run(a.qpos, ctrl[:, 12:24])
    assert np.abs(at_rest.qpos - whole.qpos).max() > 1e-3
