"""Imagined CNMP demonstrations: exploration trajectories of the seen objects, drawn as the
collection draws them but never executed, labelled with the trained encoders' symbols.

A symbol's trajectory depends on where the object stands (gamma's p_0), and the recorded
interactions hold a few dozen per symbol. The action encoder reads the joint trajectory alone, so
any trajectory the exploration could have sent has an action symbol without physics; the object
symbol is the object's own (the majority over its training rows). The CNMP then learns the same
mapping (z_a, z_o, p_0) -> trajectory from many more starts. Their row seeds are a stream of
their own (rows from IMAGINED_START of each object), never a recorded interaction's.
"""

from __future__ import annotations

import functools

import numpy as np

from symjax.config import Config, SimConfig
from symjax.sim.explore import plan_interactions, row_seeds
from symjax.sim.scene import build_scene
from symjax.train.inference import Trained

IMAGINED_START = 5_000_000  # first row index of an object's imagined seeds (1e7 rows per object)


def imagined(
    cfg: Config, trained: Trained, objects, seen: dict[str, int], n: int, seed_index: int = 0
) -> dict[str, np.ndarray]:
    """n imagined demonstrations per object of `seen` ({name: its object symbol}); `objects`:
    the dataset's objects, whose index in it seeds an object's rows (as the collection's) ->
    {"actions" [N, T, 7], "z_o" [N], "z_a" [N], "init_pos" [N, 3]}."""
    parts: dict[str, list] = {"actions": [], "z_o": [], "z_a": [], "init_pos": []}
    for name, z_o in seen.items():
        ctrl, init_pos = trajectories(cfg.sim, cfg.collect.seed, list(objects).index(name), name, n)
        parts["actions"].append(ctrl)
        parts["z_a"].append(trained.action_symbols(ctrl, seed_index))
        parts["z_o"].append(np.full(n, z_o, np.int64))
        parts["init_pos"].append(init_pos)
    return {k: np.concatenate(v) for k, v in parts.items()}


@functools.lru_cache(maxsize=16)
def trajectories(sim: SimConfig, seed: int, j: int, name: str, n: int):
    """(ctrl [n, T, 7], init_pos [n, 3]) of object `name`'s (dataset index j) imagined rows,
    read-only: computed once per process (the ablation's agents label the same ones)."""
    seeds = row_seeds(seed, j, IMAGINED_START, IMAGINED_START + n)
    plan = plan_interactions(build_scene(name), sim, seeds)
    for a in (plan["ctrl"], plan["init_pos"]):
        a.flags.writeable = False
    return plan["ctrl"], plan["init_pos"]
