"""Agent folders load without running the initialisers, and the loaded agent predicts, plans and
acts bit for bit as one whose networks were built eagerly and then overwritten (the old load)."""

import dataclasses
import shutil

import numpy as np
import pytest


def _eager_load(path):
    """The reference: both networks built with real random init, then their Params overwritten
    from the folder (what load_agent did before it built them abstractly)."""
    import json

    from flax import nnx

    from symjax.act.agent import Agent, jax_stack
    from symjax.config import from_dict
    from symjax.library import EffectLibrary
    from symjax.models.cnmp import CNMP
    from symjax.train.ckpt import load_arrays
    from symjax.train.data import Norm
    from symjax.train.inference import Controller, Trained, TrajNorm, build_model

    meta = json.loads((path / "agent.json").read_text())
    made = from_dict(meta["config"])
    graphdef, params, rest = nnx.split(
        build_model(made, meta["variant"], meta["seed"]), nnx.Param, ...
    )
    params = jax_stack(load_arrays(path / "effect_net.npz", params))
    trained = Trained(
        made, meta["variant"], (meta["seed"],), graphdef, params, rest,
        Norm.from_dict(meta["effect_norm"]), None,
    )  # fmt: skip
    G = made.model.s_a + made.model.s_o + 3
    c_graph, c_params, c_rest = nnx.split(CNMP(G, made.cnmp, nnx.Rngs(0)), nnx.Param, ...)
    controller = Controller(
        c_graph, load_arrays(path / "cnmp.npz", c_params), c_rest,
        TrajNorm.from_dict(meta["cnmp_norm"]), made.sim.T, made.model.s_o, made.model.s_a,
    )  # fmt: skip
    library = EffectLibrary.load(path / "library.npz")
    return Agent(trained, library, controller, 0, meta["seen_symbols"], made)


@pytest.fixture(scope="module")
def saved(tmp_path_factory, debug_cfg):
    """(cfg, folder): a debug agent with deterministic weights (tests/agent_folder.py)."""
    from agent_folder import random_agent

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    return cfg, random_agent(cfg, tmp_path_factory.mktemp("agent") / "agent")


def _leaves(*trees):
    import jax

    return [x for t in trees for x in jax.tree.leaves(t)]


def _outputs(cfg, agent, predict):
    """Every array the agent makes from fixed inputs: effects and symbols, the decoded library,
    an object's visual symbol, trajectories and a plan."""
    from symjax.act.run_tasks import object_symbol
    from symjax.library import decode_all
    from symjax.planning import PlanParams, plan

    rng = np.random.default_rng(1)
    tr, m = agent.trained, cfg.model
    size = cfg.sim.depth_size
    depth = rng.uniform(0, 0.05, (3, size, size)).astype(np.float32)
    actions = (agent.trained.norm.action_mean + 0.2 * rng.normal(size=(3, cfg.sim.T, 7))).astype(
        np.float32
    )
    # Trained.predict, through one compiled function for all agents (they share the graphdef)
    n = tr.norm
    e, zo, za = predict(tr.params, tr.rest, depth, (actions - n.action_mean) / n.action_std)
    e = np.asarray(e) * n.effect_std + n.effect_mean
    z_o = object_symbol(tr, "cube", cfg)
    traj = agent.controller.trajectory(z_o, np.arange(4), np.tile([0.6, 0.0, 0.03], (4, 1)),
                                       tr.norm.action_mean)  # fmt: skip
    lib = agent.library
    start = np.array([0.6, 0.0, 0.025])
    p = plan(lib.for_object(z_o), lib.allowed(z_o), start, start + [0.05, 0.05, 0],
             PlanParams.from_config(cfg.plan), "numpy")  # fmt: skip
    return {
        "effects": e,
        "z_o": np.asarray(zo),
        "z_a": np.asarray(za),
        "decoded": np.asarray(decode_all(tr.model(0), m.s_o, m.s_a)),
        "trajectory": traj,
        "plan": np.asarray(p.positions),
        "plan_steps": np.asarray(p.steps),
        "z_o_visual": np.asarray(z_o),
    }


@pytest.mark.slow  # ~22 s; every agent command and test_shipped load through the fast path
def test_fast_load_acts_as_eager_load(saved, tmp_path):
    import jax

    from symjax.act.agent import STATE_FILES, load_agent
    from symjax.act.agent_meta import seal
    from symjax.io import read_json, write_json
    from symjax.train.inference import make_predict_fn

    cfg, path = saved
    old = tmp_path / "old_folder"  # a folder saved without the non-Param state
    shutil.copytree(path, old)
    for name in STATE_FILES:
        (old / name).unlink()
    write_json(old / "agent.json", seal(read_json(old / "agent.json"), old))
    ref = _eager_load(path)
    agents = {"stored state": load_agent(path, cfg), "rebuilt state": load_agent(old, cfg)}
    for agent in agents.values():
        leaves = _leaves(agent.trained.params, agent.trained.rest, agent.controller.params,
                         agent.controller.rest)  # fmt: skip
        assert not any(isinstance(x, jax.ShapeDtypeStruct) for x in leaves)
        assert agent.trained.graphdef == ref.trained.graphdef
        assert agent.controller.graphdef == ref.controller.graphdef
        for a, b in zip(_leaves(agent.trained.rest), _leaves(ref.trained.rest), strict=True):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert agent.config == cfg and agent.seen_symbols == {"cube": 0}
        assert agent.action_primitives == {1: "push", 3: "pick_place_y"}
    # the debug network has a fixed positional encoding: the rebuilt state is not trivially empty
    assert _leaves(ref.trained.rest)
    predict = jax.jit(
        jax.vmap(make_predict_fn(ref.trained.graphdef), in_axes=(0, None, None, None))
    )
    want = _outputs(cfg, ref, predict)
    for how, agent in agents.items():
        got = _outputs(cfg, agent, predict)
        for k, v in want.items():
            np.testing.assert_array_equal(got[k], v, err_msg=f"{how}: {k}")


def test_load_refuses_a_damaged_state_file(saved, tmp_path):
    from symjax.act.agent import STATE_FILES, AgentError, load_agent

    _, path = saved
    bad = tmp_path / "bad"
    shutil.copytree(path, bad)
    (bad / STATE_FILES[0]).write_bytes(b"not a zip")
    with pytest.raises(AgentError, match=STATE_FILES[0]):
        load_agent(bad)


def test_action_primitives_is_the_majority_per_symbol():
    from symjax.act.agent import action_primitives

    z_a = np.array([0, 0, 0, 2, 2, 5])
    prim = np.array([1, 1, 0, 2, 0, 0])  # 2: a tie, the first primitive wins (bincount argmax)
    assert action_primitives(z_a, prim) == {0: "pick_place_x", 2: "push", 5: "push"}


def test_abstract_split_rebuilds_rng_state_and_fixed_buffers():
    """Non-Param state of another kind than the debug network's: a dropout's RNG key and count
    and a buffer computed from constants come out as eager construction makes them; the params
    stay abstract."""
    import jax
    import jax.numpy as jnp
    from flax import nnx

    from symjax.act.agent import abstract_split

    class Net(nnx.Module):
        def __init__(self, rngs):
            self.lin = nnx.Linear(3, 4, rngs=rngs)
            self.drop = nnx.Dropout(0.5, rngs=rngs)
            self.buf = nnx.Variable(jnp.cos(jnp.arange(5.0)) * 3)

    def make():
        return Net(nnx.Rngs(params=1, dropout=7))

    graphdef, params, rest = abstract_split(make)
    g0, p0, r0 = nnx.split(make(), nnx.Param, ...)
    assert graphdef == g0
    assert all(isinstance(x, jax.ShapeDtypeStruct) for x in jax.tree.leaves(params))
    assert jax.tree.structure(params) == jax.tree.structure(p0)
    got, want = jax.tree.leaves(rest), jax.tree.leaves(r0)
    assert len(got) == len(want) >= 3  # the key, the count, the buffer
    for a, b in zip(got, want, strict=True):
        if jax.dtypes.issubdtype(b.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
