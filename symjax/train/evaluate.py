"""Evaluation of trained effect networks: Table I's position error and the symbol statistics."""

from __future__ import annotations

import numpy as np

from symjax.data.dataset import Dataset
from symjax.models.bottleneck import bits_to_int
from symjax.sim.primitives import PRIMITIVES
from symjax.train.loop import Trained
from symjax.train.losses import position_error_cm


def effect_errors_cm(tr: Trained, ds: Dataset, idx: np.ndarray | None = None) -> np.ndarray:
    """Position-effect error (cm) of every seed on rows idx (default: the held-out test split)."""
    idx = tr.splits.test if idx is None else idx
    pred, _, _ = tr.predict(ds.arrays["depth"][idx], ds.arrays["actions"][idx])
    target = ds.arrays["effects"][idx]
    return np.array([float(position_error_cm(p, target)) for p in pred])


def symbols(tr: Trained, ds: Dataset, idx: np.ndarray, seed_index: int = 0):
    """Integer object and action symbols [N] of rows idx for one seed."""
    _, zo, za = tr.predict(ds.arrays["depth"][idx], ds.arrays["actions"][idx])
    return np.asarray(bits_to_int(zo[seed_index])), np.asarray(bits_to_int(za[seed_index]))


def symbol_stats(
    tr: Trained, ds: Dataset, idx: np.ndarray | None = None, seed_index: int = 0
) -> dict:
    """Distinct symbols in use, contingency tables object x z_o and primitive x z_a, and how the
    push / carry directions spread over action symbols (circular mean and resultant length)."""
    idx = np.arange(ds.n) if idx is None else idx
    zo, za = symbols(tr, ds, idx, seed_index)
    obj, prim = ds.arrays["object"][idx], ds.arrays["primitive"][idx]
    direction = ds.arrays["params"][idx, 0]
    s_o, s_a = tr.cfg.model.s_o, tr.cfg.model.s_a
    obj_table = {
        name: np.bincount(zo[obj == j], minlength=2**s_o).tolist()
        for j, name in enumerate(ds.objects)
    }
    prim_table = {
        name: np.bincount(za[prim == p], minlength=2**s_a).tolist()
        for p, name in enumerate(PRIMITIVES)
    }
    spread = {}
    for a in np.unique(za):
        sel = za == a
        c = np.exp(1j * direction[sel]).mean()
        spread[int(a)] = {
            "n": int(sel.sum()),
            "mean_direction_deg": float(np.degrees(np.angle(c)) % 360),
            "resultant_length": float(abs(c)),
            "primitives": np.bincount(prim[sel], minlength=len(PRIMITIVES)).tolist(),
        }
    # push vs pick-and-place: share of rows whose z_a is used (mostly) by the other primitive kind
    is_push = prim == 0
    push_syms = {a for a in np.unique(za) if is_push[za == a].mean() > 0.5}
    mixed = float(np.mean(np.isin(za, list(push_syms)) != is_push))
    return {
        "distinct_z_o": int(len(np.unique(zo))),
        "distinct_z_a": int(len(np.unique(za))),
        "object_x_z_o": obj_table,
        "primitive_x_z_a": prim_table,
        "z_a_directions": spread,
        "push_vs_pick_confusion": mixed,
    }
