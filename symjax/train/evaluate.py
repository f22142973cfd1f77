"""Evaluation of trained effect networks: Table I's position error and the symbol statistics."""

from __future__ import annotations

import numpy as np

from symjax.data.dataset import Dataset
from symjax.data.stats import cells
from symjax.models.bottleneck import bits_to_int
from symjax.sim.primitives import PRIMITIVES
from symjax.train.inference import Trained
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


USE_SHARE = 0.02  # a code is "in use" by a primitive when it holds this share of its rows


def codes_in_use(za: np.ndarray, prim: np.ndarray, n_codes: int) -> dict[str, int]:
    """Per primitive, how many action codes hold at least USE_SHARE of its rows."""
    out = {}
    for p, name in enumerate(PRIMITIVES):
        counts = np.bincount(za[prim == p], minlength=n_codes)
        out[name] = int((counts >= max(1.0, USE_SHARE * counts.sum())).sum()) if counts.sum() else 0
    return out


def stage1_codes(za: np.ndarray, prim: np.ndarray, s_a: int, k: int) -> dict:
    """What the first k action bits (the stage-1 code) do per primitive: the code counts of each,
    and `collapsed`: a bit with under 1 % of the rows on one side, or two primitives whose rows
    mostly share one stage-1 code (the bottleneck then cannot tell them apart)."""
    code = za >> (s_a - k)
    table = {
        name: np.bincount(code[prim == p], minlength=2**k).tolist()
        for p, name in enumerate(PRIMITIVES)
    }
    bits = (code[:, None] >> np.arange(k - 1, -1, -1)) & 1
    dead = bool(np.any(np.minimum(bits.mean(0), 1 - bits.mean(0)) < 0.01)) if len(code) else True
    major = [int(np.argmax(c)) for c in table.values() if sum(c)]
    return {"codes": table, "collapsed": dead or len(set(major)) < len(major)}


def layout_floor_cm(
    cells_fit: np.ndarray, effects_fit: np.ndarray, cells_eval: np.ndarray, effects: np.ndarray
) -> tuple[np.ndarray, float]:
    """The error (cm, L1 over xyz, mean over time) [N] of predicting each row's position effect
    [N, T, 3] by the mean effect of the fitting rows in its symbol cell (cells_eval [N] and
    cells_fit [M]: one integer per (z_o, z_a)): the best any decoder that sees only the symbols
    can do under this layout, up to the mean's being the L2 and not the L1 optimum. A cell no
    fitting row holds is predicted by the mean of all fitting rows; returns also the share of
    rows in such cells."""
    keys, inv = np.unique(cells_fit, return_inverse=True)
    sums = np.zeros((len(keys),) + effects_fit.shape[1:])
    np.add.at(sums, inv, effects_fit)
    means = sums / np.bincount(inv, minlength=len(keys))[:, None, None]
    pos = np.searchsorted(keys, cells_eval).clip(0, len(keys) - 1)
    seen = keys[pos] == cells_eval
    pred = np.where(seen[:, None, None], means[pos], effects_fit.mean(0))
    return 100 * np.abs(pred - effects).sum(-1).mean(-1), float(1 - seen.mean())


# cells of the shared-symbol comparison: primitive x 8 direction sectors (lifts pooled)
GAP_DIRECTIONS = 8


def _cell_gap(a: np.ndarray, b: np.ndarray, ca: np.ndarray, cb: np.ndarray) -> tuple[float, int]:
    """Mean over the cells both hold (2+ rows each) of the L1 (cm, over xyz, mean over time)
    between the mean position effects [T, 3] of rows a [Na, T, 3] and b in that cell."""
    gaps = []
    for k in np.intersect1d(ca, cb):
        x, y = a[ca == k], b[cb == k]
        if len(x) >= 2 and len(y) >= 2:
            gaps.append(100 * np.abs(x.mean(0) - y.mean(0)).sum(-1).mean())
    return (float(np.mean(gaps)) if gaps else float("nan")), len(gaps)


def shared_symbol_gaps(object_symbols: dict[str, int], ds: Dataset, rows: np.ndarray) -> list:
    """For each pair of objects that one seed gives the same object symbol (object_symbols
    {name: z_o}): how far their recorded position effects lie apart under the same action
    (`gap_cm`: the mean over primitive x direction cells of the L1 between the two objects'
    cell means, on rows `rows`), against the same measure between two halves of one object's
    rows divided by sqrt 2 (`noise_cm`, both objects averaged; a half's mean is noisier by sqrt 2
    than a whole object's): objects of one behaviour have a gap near the noise.
    -> [{objects: [a, b], z_o, gap_cm, noise_cm, cells}]."""
    a = ds.arrays
    eff = a["effects"][rows][..., :3]
    cell = cells(a["primitive"][rows], a["params"][rows], GAP_DIRECTIONS, 1)
    obj = a["object"][rows]
    idx = {name: ds.objects.index(name) for name in object_symbols}
    out = []
    names = sorted(object_symbols, key=ds.objects.index)
    for i, x in enumerate(names):
        for y in names[i + 1 :]:
            if object_symbols[x] != object_symbols[y]:
                continue
            mx, my = obj == idx[x], obj == idx[y]
            gap, n = _cell_gap(eff[mx], eff[my], cell[mx], cell[my])
            halves = []
            for m in (mx, my):  # every other row of each cell to each half
                r = np.nonzero(m)[0]
                r = r[np.argsort(cell[r], kind="stable")]
                h1, h2 = r[0::2], r[1::2]
                halves.append(_cell_gap(eff[h1], eff[h2], cell[h1], cell[h2])[0])
            out.append({"objects": [x, y], "z_o": int(object_symbols[x]),
                        "gap_cm": gap, "noise_cm": float(np.nanmean(halves) / np.sqrt(2)),
                        "cells": n})  # fmt: skip
    return out


def seed_report(
    tr: Trained, ds: Dataset, idx: np.ndarray, fit: np.ndarray | None = None
) -> list[dict]:
    """Per seed, on rows idx: the position-effect error (cm; the paper's L1 over xyz, and the
    per-element mean absolute error, a third of it) overall, per object and per primitive; the
    object symbol of each object (majority) and how many are distinct; action codes in use per
    primitive; the stage-1 codes and whether the bottleneck collapsed there; for objects that
    share an object symbol, how far their recorded effects differ (`shared_symbol_gaps`, over
    every interaction of the dataset). With fit (the training rows): the layout floor
    (`layout_floor_cm`, cells fitted on those rows) overall and per object, and the share of
    rows idx in cells no training row holds."""
    a = ds.arrays
    pred, zo, za = tr.predict(a["depth"][idx], a["actions"][idx])
    target = a["effects"][idx]
    obj, prim = a["object"][idx], a["primitive"][idx]
    if fit is not None:
        _, zo_fit, za_fit = tr.predict(a["depth"][fit], a["actions"][fit])
        fit_effects, fit_prim = a["effects"][fit][..., :3], a["primitive"][fit]
        # hand-made action cells (primitive x direction sector), the same for every seed
        n_hand = len(PRIMITIVES) * GAP_DIRECTIONS
        hand_fit = cells(fit_prim, a["params"][fit], GAP_DIRECTIONS, 1)
        hand = cells(prim, a["params"][idx], GAP_DIRECTIONS, 1)
    s_a = tr.cfg.model.s_a
    k = tr.cfg.train.stage1_action_bits
    by_object = lambda v: {n: float(v[obj == j].mean()) for j, n in enumerate(ds.objects)  # noqa: E731
                           if (obj == j).any()}  # fmt: skip
    out = []
    for s, seed in enumerate(tr.seeds):
        l1 = 100 * np.abs(pred[s][..., :3] - target[..., :3]).sum(-1).mean(-1)  # [N] cm
        zo_s, za_s = np.asarray(bits_to_int(zo[s])), np.asarray(bits_to_int(za[s]))
        objects = {
            name: int(np.bincount(zo_s[obj == j]).argmax())
            for j, name in enumerate(ds.objects)
            if (obj == j).any()
        }
        out.append(
            {
                "seed": int(seed),
                "effect_error_cm": float(l1.mean()),
                "effect_mae_cm": float(l1.mean() / 3),
                "error_by_object_cm": by_object(l1),
                "error_by_primitive_cm": {
                    n: float(l1[prim == p].mean())
                    for p, n in enumerate(PRIMITIVES)
                    if (prim == p).any()
                },
                "object_symbols": objects,
                "distinct_object_symbols": len(set(objects.values())),
                "action_codes_per_primitive": codes_in_use(za_s, prim, 2**s_a),
                "stage1": stage1_codes(za_s, prim, s_a, k),
                # every interaction's recorded effects (not only rows idx) tell behaviours apart
                "shared_object_symbols": shared_symbol_gaps(objects, ds, np.arange(ds.n)),
            }
        )
        if fit is not None:
            zo_f, za_f = np.asarray(bits_to_int(zo_fit[s])), np.asarray(bits_to_int(za_fit[s]))
            floor, unseen = layout_floor_cm(
                zo_f * 2**s_a + za_f, fit_effects, zo_s * 2**s_a + za_s, target[..., :3]
            )
            # the same floor with the hand-made action cells in place of z_a: what action codes
            # that split each primitive by direction alone would give with these object symbols
            direction_floor, _ = layout_floor_cm(
                zo_f * n_hand + hand_fit, fit_effects, zo_s * n_hand + hand, target[..., :3]
            )
            out[-1] |= {
                "layout_floor_cm": float(floor.mean()),
                "layout_floor_by_object_cm": by_object(floor),
                "layout_unseen_cells": unseen,
                "direction_floor_cm": float(direction_floor.mean()),
                # on the training rows: a handful of rows per code would read as sharp
                "direction_resultant": direction_resultant(za_f, fit_prim, a["params"][fit]),
                "start_r2": start_r2(za_f, fit_prim, a["init_pos"][fit]),
            }
    return out


def direction_resultant(z_a: np.ndarray, primitive: np.ndarray, params: np.ndarray) -> dict:
    """{primitive: mean over its rows of the resultant length of the directions (params[:, 0])
    of the rows sharing its action code}: 1 when every code holds one direction, about 0.97 for
    8 equal sectors, lower when codes mix directions."""
    out = {}
    for p, name in enumerate(PRIMITIVES):
        m = primitive == p
        if not m.any():
            continue
        r = [np.abs(np.exp(1j * params[m & (z_a == c), 0]).mean()) * np.sum(m & (z_a == c))
             for c in np.unique(z_a[m])]  # fmt: skip
        out[name] = float(np.sum(r) / m.sum())
    return out


def start_r2(z_a: np.ndarray, primitive: np.ndarray, start: np.ndarray) -> dict:
    """{primitive: share of the variance of its rows' start positions (start[:, :2], x and y
    pooled) that their action codes explain}: 0 when the codes do not depend on where the object
    stood (the effects, relative to the start, do not), 1 when each code holds one place."""
    out = {}
    for p, name in enumerate(PRIMITIVES):
        m = primitive == p
        if m.sum() < 2:
            continue
        xy, codes = start[m, :2], z_a[m]
        total = np.square(xy - xy.mean(0)).sum()
        within = sum(np.square(xy[codes == c] - xy[codes == c].mean(0)).sum()
                     for c in np.unique(codes))  # fmt: skip
        out[name] = float(1 - within / max(total, 1e-12))
    return out
