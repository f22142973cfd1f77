"""The oracle and few-shot stages batched over the stage give the per-scene batching's records test
by test; exact IK serves several objects in one call with each row as in its own object's batch."""

import dataclasses

import numpy as np
import pytest

from symjax.io import read_jsonl


def test_ik_controller_rows_of_several_objects_equal_their_own_batches(sim_cfg):
    """One call with per-row half extents and groups equals, row for row and bit for bit, each
    group's call alone with its object's half extent, padded to a power of two (as each scene's
    batch called it): a group of one alone, the others sharing padded chunks."""
    import jax
    import jax.numpy as jnp

    from symjax.act.oracle import ActionTable, IkController, _pow2
    from symjax.sim.primitives import primitive_trajectory
    from symjax.sim.scene import build_scene

    rng = np.random.default_rng(0)
    A = 6
    table = ActionTable(rng.integers(0, 3, A), rng.uniform(-3, 3, A), rng.uniform(0, 0.1, A),
                        np.ones(A, int))  # fmt: skip
    objs = ("cube", "block_x", "block_z")
    sizes = (3, 1, 2)
    groups = np.repeat(np.arange(3), sizes)
    half = np.stack([build_scene(objs[g]).half_extent for g in groups])
    z_a = rng.integers(0, A, len(groups))
    p0 = np.c_[rng.uniform(0.4, 0.6, (len(groups), 2)), np.full(len(groups), 0.03)]
    both = IkController(table, None, sim_cfg).trajectory(None, z_a, p0, None, half, groups)

    def one(p, h, prim, d, lift):
        return primitive_trajectory(p, h, prim, d, lift, sim_cfg.T, sim_cfg.distance,
                                    sim_cfg.ik_iters)[0]  # fmt: skip

    old = jax.jit(jax.vmap(one, in_axes=(0, None, 0, 0, 0)))  # one object's half extent
    for g, obj in enumerate(objs):
        rows = np.nonzero(groups == g)[0]
        own = IkController(table, build_scene(obj).half_extent, sim_cfg)
        np.testing.assert_array_equal(both[rows], own.trajectory(None, z_a[rows], p0[rows]))
        pad = _pow2(len(rows)) - len(rows)
        idx = np.pad(rows, (0, pad), mode="edge")
        ref = old(jnp.asarray(p0[idx], jnp.float32),
                  jnp.asarray(build_scene(obj).half_extent, jnp.float32),
                  jnp.asarray(table.primitive[z_a[idx]]),
                  jnp.asarray(table.direction[z_a[idx]], jnp.float32),
                  jnp.asarray(table.lift[z_a[idx]], jnp.float32))  # fmt: skip
        np.testing.assert_array_equal(both[rows], np.asarray(ref)[: len(rows)])


@pytest.fixture(scope="module")
def small_run(debug_run):
    """The debug run with 3 tests per task (several target heights in Task 2) on both training
    objects, 2 steps at most."""
    cfg, root, ds, agent = debug_run
    plan = dataclasses.replace(cfg.plan, tests_per_object=3, task_objects=ds.objects, d_max=2)
    return dataclasses.replace(cfg, plan=plan), root, ds, agent


# slow (40 s: both paths of the oracle stage, simulator rows included); the default run keeps the
# IkController rows test above and test_exec_batch's stage-vs-scene equality of the tasks stage
@pytest.mark.slow
def test_oracle_stage_batching_equals_scene_batching_record_by_record(small_run, tmp_path):
    from symjax.stages.oracle import TESTS, main

    cfg, _, ds, agent = small_run
    res = {}
    for mode in ("scene", "stage"):
        res[mode] = main(cfg, ds, agent, tmp_path / mode, "cpu", progress=False, batching=mode)
    old, new = read_jsonl(tmp_path / "scene" / TESTS), read_jsonl(tmp_path / "stage" / TESTS)
    oracles = [r for r in old if r["method"] in ("ik", "oracle")]  # beside the simulator's
    assert len(oracles) == 2 * 2 * 2 * 3  # objects x rows x tasks x tests
    assert new == old
    assert res["stage"]["task1_error_cm"] == res["scene"]["task1_error_cm"]
    assert any(r["steps"] for r in new)  # something was executed
    assert len({r["target_height"] for r in new if r["task"] == 2}) > 1  # several scenes


# slow (10 s); the default run keeps tests/test_fewshot.py's Table III end to end (the batched path)
@pytest.mark.slow
def test_fewshot_stage_batching_equals_scene_batching_record_by_record(small_run, tmp_path):
    from symjax.stages.table3 import TESTS, main

    cfg, _, _, agent = small_run
    objs = ("torus", "cylinder")
    for mode in ("scene", "stage"):
        main(cfg, agent, tmp_path / mode, "cpu", objects=objs, batching=mode)
    old, new = read_jsonl(tmp_path / "scene" / TESTS), read_jsonl(tmp_path / "stage" / TESTS)
    assert len(old) == len(objs) * 2 * 2 * 3  # objects x symbols x tasks x tests
    assert new == old
