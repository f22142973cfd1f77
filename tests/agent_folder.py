"""A saved agent folder for tests, without a dataset or training: deterministic random weights."""

import numpy as np


def random_agent(cfg, out):
    """An agent of `cfg`'s networks with deterministic non-trivial weights, saved by save_agent
    into folder `out` (-> out); its library random effects of a few cm with full support, its
    seen objects {"cube": 0}, its action primitives {1: push, 3: pick_place_y}. The networks are
    built abstractly (a test that needs the eager build makes it itself)."""
    import jax
    from flax import nnx

    from symjax.act.agent import Agent, abstract_split, jax_stack, save_agent
    from symjax.library import EffectLibrary
    from symjax.models.cnmp import CNMP
    from symjax.sim.scene import HOME_CTRL
    from symjax.train.data import Norm
    from symjax.train.inference import Controller, Trained, TrajNorm, build_model

    m = cfg.model
    rng = np.random.default_rng(0)

    def fill(tree):
        return jax.tree.map(lambda x: (0.1 * rng.normal(size=x.shape)).astype(x.dtype), tree)

    graphdef, params, rest = abstract_split(lambda: build_model(cfg, "ours", 3))
    norm = Norm(
        np.zeros(7, np.float32), np.full(7, 0.05, np.float32),
        HOME_CTRL.astype(np.float32), np.full(7, 0.3, np.float32),
    )  # fmt: skip
    trained = Trained(cfg, "ours", (3,), graphdef, jax_stack(fill(params)), rest, norm, None)
    G = m.s_a + m.s_o + 3
    c_graph, c_params, c_rest = abstract_split(lambda: CNMP(G, cfg.cnmp, nnx.Rngs(0)))
    traj = TrajNorm(HOME_CTRL.astype(np.float32), np.full(7, 0.05, np.float32))
    ctl = Controller(c_graph, fill(c_params), c_rest, traj, cfg.sim.T, m.s_o, m.s_a)
    E = rng.normal(0, 0.03, (2**m.s_o, 2**m.s_a, cfg.sim.T, 3)).astype(np.float32)
    library = EffectLibrary(E, np.full((2**m.s_o, 2**m.s_a), 5), 1)
    agent = Agent(trained, library, ctl, 0, {"cube": 0}, cfg, {1: "push", 3: "pick_place_y"})
    return save_agent(agent, cfg, out)
