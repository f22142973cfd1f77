"""The acting agent of one trained effect network: its effect library and its CNMP controller."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from symjax.config import Config
from symjax.data.dataset import Dataset
from symjax.library import EffectLibrary, library_from_symbols


@dataclasses.dataclass
class Agent:
    trained: object  # symjax.train.loop.Trained
    library: EffectLibrary
    controller: object  # symjax.train.cnmp_loop.Controller
    seed_index: int = 0


def build_agent(
    cfg: Config, ds: Dataset, trained, out: str | Path, seed_index: int = 0, progress: bool = True
) -> Agent:
    """Library of seed `seed_index` (saved to out/library.npz) and a CNMP trained on the training
    rows with gamma = [z_a, z_o, p_0] from that seed's hard symbols (out/cnmp, resumable)."""
    import jax.numpy as jnp

    from symjax.models.bottleneck import int_to_bits
    from symjax.models.cnmp import gammas_from_symbols
    from symjax.train.cnmp_loop import train_cnmp
    from symjax.train.evaluate import symbols

    out = Path(out)
    rows = trained.splits.train
    zo, za = symbols(trained, ds, rows, seed_index)  # once: for the support and for gamma
    library = library_from_symbols(trained, zo, za, cfg.plan.support_threshold, seed_index)
    library.save(out / "library.npz")
    gammas = gammas_from_symbols(
        np.asarray(int_to_bits(jnp.asarray(zo), cfg.model.s_o)),
        np.asarray(int_to_bits(jnp.asarray(za), cfg.model.s_a)),
        ds.arrays["init_pos"][rows],
    )
    controller = train_cnmp(
        cfg, ds.arrays["actions"][rows], np.asarray(gammas), out / "cnmp", progress=progress
    )
    return Agent(trained, library, controller, seed_index)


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
    given, its seed 0 network is the agent's (loaded, or finished there) instead of a new run."""
    from symjax.data.dataset import load_dataset
    from symjax.train.loop import train_variant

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
