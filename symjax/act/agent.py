"""The acting agent of one trained effect network: its effect library and its CNMP controller,
built once from a training run and saved as a small self-contained folder that is loaded, never
retrained, by every evaluation (the paper-scale agent ships with results/paper)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from flax import nnx
from jax.extend.core import Var

# the agent.json readers live in agent_meta (no JAX: the CLI reads them before parsing);
# imported from here as before
from symjax.act.agent_meta import AGENT_FORMAT as AGENT_FORMAT
from symjax.act.agent_meta import AgentError as AgentError
from symjax.act.agent_meta import read_agent_config as read_agent_config
from symjax.act.agent_meta import read_agent_meta, seal, verify_files
from symjax.config import Config, differences
from symjax.data.dataset import Dataset, load_dataset
from symjax.io import write_json
from symjax.library import EffectLibrary, library_from_symbols, spread_distance
from symjax.models.bottleneck import bits_to_int, int_to_bits
from symjax.models.cnmp import CNMP, gammas_from_symbols
from symjax.sim.primitives import PRIMITIVES
from symjax.spread import load_spread, residual_spread, save_spread
from symjax.train.ckpt import CheckpointError, load_arrays, save_arrays
from symjax.train.cnmp_loop import train_cnmp
from symjax.train.data import Norm
from symjax.train.imagined import imagined
from symjax.train.inference import Controller, Trained, TrajNorm, build_model
from symjax.train.loop import train_variant

# the effect network's and the CNMP's non-Param state; an agent saved without them (older folders)
# has it rebuilt at load (`abstract_split`)
STATE_FILES = ("effect_state.npz", "cnmp_state.npz")
SPREAD_FILE = "effect_spread.npz"  # the decoder's residual variance per (z_o, z_a); older: absent


@dataclasses.dataclass
class Agent:
    trained: Trained  # one seed when loaded
    library: EffectLibrary
    controller: Controller
    seed_index: int = 0
    # the seen objects the network was trained on and the object symbol each has (majority over
    # its training rows): few-shot categorisation names the nearest seen object by them
    seen_symbols: dict = dataclasses.field(default_factory=dict)
    config: Config | None = None  # the config the agent was made with (agent.json records it)
    # each action symbol's majority exploration primitive over its training rows (sim.primitives
    # names), for people reading a plan; empty for folders saved without it
    action_primitives: dict = dataclasses.field(default_factory=dict)
    # the decoder's standardised residual variance [2^s_o, 2^s_a, 7] on the training rows, by
    # which few-shot matching weighs each symbol's prediction; None for folders saved without it
    spread: np.ndarray | None = None


def select_seed(trained: Trained) -> int:
    """The index of the seed with the lowest best validation loss (the held-out test rows stay
    unseen by the choice); 0 when the losses are unknown or none is finite."""
    v = trained.best_val
    if v is None or not np.isfinite(v).any():
        return 0
    return int(np.argmin(np.where(np.isfinite(v), v, np.inf)))


def build_agent(
    cfg: Config,
    ds: Dataset,
    trained: Trained,
    out: str | Path,
    seed_index: int | None = None,
    progress: bool = True,
) -> Agent:
    """Library of seed `seed_index` (None: `select_seed`; saved to out/library.npz) and a CNMP
    trained on the training rows with gamma = [z_a, z_o, p_0] from that seed's hard symbols,
    and on cfg.cnmp.imagined imagined demonstrations per seen object (train/imagined.py;
    out/cnmp, resumable)."""
    out = Path(out)
    seed_index = select_seed(trained) if seed_index is None else seed_index
    rows = trained.splits.train
    zo, za, spread = training_symbols(trained, ds, rows, seed_index)  # once, for all three
    library = library_from_symbols(trained, zo, za, cfg.plan.support_threshold, seed_index)
    library.save(out / "library.npz")
    library = with_spread(library, spread, trained.norm.effect_std)
    obj, prim = ds.arrays["object"][rows], ds.arrays["primitive"][rows]
    seen = {
        n: int(np.bincount(zo[obj == j]).argmax())
        for j, n in enumerate(ds.objects)
        if (obj == j).any()
    }
    demos = {"actions": ds.arrays["actions"][rows], "z_o": zo, "z_a": za,
             "init_pos": ds.arrays["init_pos"][rows]}  # fmt: skip
    if cfg.cnmp.imagined:
        extra = imagined(cfg, trained, ds.objects, seen, cfg.cnmp.imagined, seed_index)
        demos = {k: np.concatenate([v, extra[k]]) for k, v in demos.items()}
    gammas = gammas_from_symbols(
        np.asarray(int_to_bits(jnp.asarray(demos["z_o"]), cfg.model.s_o)),
        np.asarray(int_to_bits(jnp.asarray(demos["z_a"]), cfg.model.s_a)),
        demos["init_pos"],
    )
    controller = train_cnmp(
        cfg, demos["actions"], np.asarray(gammas), out / "cnmp", progress=progress
    )
    agent = Agent(
        trained, library, controller, seed_index, seen, cfg, action_primitives(za, prim), spread
    )
    save_agent(agent, cfg, out)  # with every seed's validation loss, by which it was chosen
    return own_seed(agent)


def own_seed(agent: Agent) -> Agent:
    """The agent holding only its own seed's network (seed_index 0), as `load_agent` gives it:
    every consumer then reads the chosen seed's encoders, whether the agent was just built or
    loaded (a caller that asked `agent.trained` for its object symbol without the seed index
    read seed 0's encoder beside another seed's library and controller)."""
    tr, i = agent.trained, agent.seed_index
    one = dataclasses.replace(
        tr,
        seeds=(tr.seeds[i],),
        params=jax.tree.map(lambda x: x[i : i + 1], tr.params),
        best_val=None if tr.best_val is None else np.asarray(tr.best_val)[i : i + 1],
    )
    return dataclasses.replace(agent, trained=one, seed_index=0)


def training_symbols(trained: Trained, ds: Dataset, rows: np.ndarray, seed_index: int = 0):
    """Integer z_o, z_a [N] of rows for one seed and the decoder's residual spread over them
    (spread.residual_spread in standardised units) -> (z_o, z_a, spread [2^s_o, 2^s_a, 7])."""
    pred, zo, za = trained.predict(ds.arrays["depth"][rows], ds.arrays["actions"][rows])
    zo, za = (np.asarray(bits_to_int(z[seed_index])) for z in (zo, za))
    resid = (ds.arrays["effects"][rows] - pred[seed_index]) / trained.norm.effect_std
    m = trained.cfg.model
    return zo, za, residual_spread(resid, zo, za, 2**m.s_o, 2**m.s_a)


def save_agent(agent: Agent, cfg: Config, out: str | Path) -> Path:
    """The agent as a folder: agent.json (format, config, seed, seen objects' symbols, the
    normalisation statistics, the sha256 of every other file and of itself), library.npz,
    effect_spread.npz (when known), effect_net.npz (the one seed's network parameters) and
    cnmp.npz (the controller's), and the networks' non-trained state (fixed encodings) in
    effect_state.npz / cnmp_state.npz, all without pickle. -> the folder."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tr, ctl = agent.trained, agent.controller
    seed_params = jax.tree.map(lambda x: x[agent.seed_index], tr.params)
    agent.library.save(out / "library.npz")
    if agent.spread is not None:
        save_spread(out / SPREAD_FILE, agent.spread)
    else:  # not another agent's left behind
        (out / SPREAD_FILE).unlink(missing_ok=True)
    save_arrays(out / "effect_net.npz", seed_params)
    save_arrays(out / "cnmp.npz", ctl.params)
    for name, rest in zip(STATE_FILES, (tr.rest, ctl.rest), strict=True):
        # typed PRNG keys have no npz form: such state is rebuilt at load instead
        if not any(
            jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key) for x in jax.tree.leaves(rest)
        ):
            save_arrays(out / name, rest)
        else:
            (out / name).unlink(missing_ok=True)
    meta = {
        "format": AGENT_FORMAT,
        "config": cfg.to_dict(),
        "variant": tr.variant,
        "seed": int(tr.seeds[agent.seed_index]),
        # every trained seed's validation loss, by which `seed` was chosen (absent: not known)
        **({} if tr.best_val is None else {"seed_val_losses": _val_losses(tr)}),
        "seen_symbols": agent.seen_symbols,
        "action_primitives": {str(k): v for k, v in agent.action_primitives.items()},
        "effect_norm": tr.norm.to_dict(),
        "cnmp_norm": ctl.norm.to_dict(),
    }
    write_json(out / "agent.json", seal(meta, out))  # last: it records the files' sha256
    return out


def _val_losses(tr: Trained) -> dict:
    return {str(s): float(v) for s, v in zip(tr.seeds, tr.best_val, strict=True)}


def load_agent(path: str | Path, cfg: Config | None = None) -> Agent:
    """The agent saved in folder `path` (no training). With `cfg`, the agent must have been made
    under the same model, training and CNMP settings (AgentError names the first that differs)."""
    path = Path(path)
    meta = read_agent_meta(path)
    verify_files(path, meta)  # before any of them is read
    made = read_agent_config(path)
    if cfg is not None:
        diff = [
            d
            for sec in ("sim", "model", "train", "cnmp")
            for d in differences(meta["config"][sec], cfg.to_dict()[sec], sec + ".")
        ]
        if diff:
            raise AgentError(
                f"{path} was made with other settings: {', '.join(diff[:4])} differ from this "
                "config"
            )
    try:
        graphdef, params, rest = abstract_split(
            lambda: build_model(made, meta["variant"], meta["seed"]), path / STATE_FILES[0]
        )
        params = jax_stack(load_arrays(path / "effect_net.npz", params))
        trained = Trained(
            made, meta["variant"], (meta["seed"],), graphdef, params, rest,
            Norm.from_dict(meta["effect_norm"]), None,
        )  # fmt: skip
        G = made.model.s_a + made.model.s_o + 3
        c_graph, c_params, c_rest = abstract_split(
            lambda: CNMP(G, made.cnmp, nnx.Rngs(0)), path / STATE_FILES[1]
        )
        c_params = load_arrays(path / "cnmp.npz", c_params)
        controller = Controller(
            c_graph, c_params, c_rest, TrajNorm.from_dict(meta["cnmp_norm"]), made.sim.T,
            made.model.s_o, made.model.s_a,
        )  # fmt: skip
        library = EffectLibrary.load(path / "library.npz")
        spread = load_spread(path / SPREAD_FILE, library.support.shape)
        library = with_spread(library, spread, trained.norm.effect_std)
    except (CheckpointError, ValueError) as exc:
        raise AgentError(f"{path}: {exc}") from None
    named = {int(k): v for k, v in meta.get("action_primitives", {}).items()}
    return Agent(trained, library, controller, 0, meta["seen_symbols"], made, named, spread)


def with_spread(library: EffectLibrary, var: np.ndarray | None, effect_std) -> EffectLibrary:
    """The library with its pairs' spread in metres (`library.spread_distance`) from the
    residual variances var [O, A, 7] (None: as it is)."""
    if var is None:
        return library
    return dataclasses.replace(library, spread=spread_distance(var, effect_std))


def action_primitives(z_a: np.ndarray, primitive: np.ndarray) -> dict[int, str]:
    """{action symbol: name of the exploration primitive most of its rows ran} from the training
    rows' symbols z_a [N] and primitive labels [N]."""
    return {
        int(a): PRIMITIVES[int(np.bincount(primitive[z_a == a]).argmax())] for a in np.unique(z_a)
    }


def abstract_split(make, state: Path | None = None):
    """nnx.split(make(), nnx.Param, ...) without running the parameter initialisers (eager init
    compiles every initialiser apart: seconds for a model whose weights are then overwritten).
    -> (graphdef, params as jax.ShapeDtypeStruct leaves, the rest as concrete arrays).

    The rest (state that is not a Param: fixed encodings, RNG keys and counts) is read from the
    file `state` (save_arrays of it) when that exists; else make() is traced once and only the
    operations the rest depends on are run again, eagerly and one by one as construction runs
    them, so that the values are those construction gives, bit for bit."""
    box = {}

    def split():
        graphdef, params, rest = nnx.split(make(), nnx.Param, ...)
        box["graphdef"], box["rest"] = graphdef, rest
        box["params"] = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), params)
        return jax.tree.leaves(rest)

    closed = jax.make_jaxpr(split)()
    abstract_rest = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), box["rest"])
    if state is not None and Path(state).exists():
        rest = jax.tree.map(jax.device_put, load_arrays(state, abstract_rest))
        return box["graphdef"], box["params"], rest
    jaxpr = closed.jaxpr
    needed = {v for v in jaxpr.outvars if isinstance(v, Var)}
    kept = []
    for eqn in reversed(jaxpr.eqns):  # dead-code elimination: the parameters' init goes
        if eqn.effects or any(v in needed for v in eqn.outvars):
            kept.append(eqn)
            needed |= {v for v in eqn.invars if isinstance(v, Var)}
    values = jax.core.eval_jaxpr(jaxpr.replace(eqns=kept[::-1]), closed.consts)
    rest = jax.tree.unflatten(jax.tree.structure(abstract_rest), values)
    return box["graphdef"], box["params"], rest


def jax_stack(tree):
    """A leading seed axis of one on every leaf (the layout of Trained.params)."""
    # on the host, then one transfer per leaf: jnp.asarray and jnp indexing would each compile a
    # small program per leaf shape (seconds for a network)
    return jax.tree.map(lambda x: jax.device_put(np.asarray(x)[None]), tree)


def train_agent(
    cfg: Config,
    data: str | Path,
    out: str | Path,
    progress: bool = True,
    train_dir: str | Path | None = None,
):
    """Load the dataset, train (or resume) the `ours` network of the first seed into out/ours and
    its agent into out/agent. -> (dataset, agent).

    train_dir: a `symjax train` output whose `ours/` holds all of cfg.train.seeds (Table I); when
    given, its seed of lowest validation loss is the agent's (loaded, or finished there) instead
    of a new run."""
    out = Path(out)
    ds = load_dataset(data)
    if train_dir is not None:
        trained = train_variant(
            cfg, ds, "ours", Path(train_dir) / "ours", seeds=cfg.train.seeds, progress=progress
        )
    else:
        trained = train_variant(
            cfg, ds, "ours", out / "ours", seeds=cfg.train.seeds[:1], progress=progress
        )
    return ds, build_agent(cfg, ds, trained, out / "agent", progress=progress)
