"""The decoder's residual spread per (z_o, z_a): how far recorded effects lie from its mean."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from symjax.io import write_npz

FORMAT_VERSION = 1
# a cell's own residual variance is shrunk toward its action symbol's (itself shrunk toward the
# global one) as if the prior were this many rows: a cell of 3 rows is mostly its prior
PRIOR_ROWS = 5.0
# standardised variance floor (std 0.1: about 7 mm of motion, 2-6 N of force, 0.04 of contact):
# the demonstrations' own placement noise, so a cell fitted almost exactly is not infinitely sure
VAR_FLOOR = 0.01


class SpreadError(ValueError):
    """A spread file that is corrupt or does not fit the agent; the message says which."""


def residual_spread(
    resid: np.ndarray,
    z_o: np.ndarray,
    z_a: np.ndarray,
    n_o: int,
    n_a: int,
    prior_rows: float = PRIOR_ROWS,
    floor: float = VAR_FLOOR,
) -> np.ndarray:
    """Residual variance [n_o, n_a, C] of resid [N, T, C] (standardised recorded - predicted) in
    each cell (z_o, z_a) of the rows' symbols [N], per channel and pooled over time.

    A cell of n rows and mean square s2 gets (n s2 + k prior) / (n + k), k = prior_rows, where
    the prior is its z_a's variance over all object symbols shrunk the same way toward the
    global one; a cell no row carries gets its prior. Floored at `floor`."""
    sq = (np.asarray(resid, np.float64) ** 2).mean(axis=1)  # [N, C]
    z_o, z_a = np.asarray(z_o), np.asarray(z_a)
    total = np.zeros((n_o, n_a, sq.shape[-1]))
    count = np.zeros((n_o, n_a))
    np.add.at(total, (z_o, z_a), sq)
    np.add.at(count, (z_o, z_a), 1)
    glob = sq.mean(axis=0) if len(sq) else np.ones(sq.shape[-1])
    k = float(prior_rows)
    per_a = (total.sum(0) + k * glob) / (count.sum(0) + k)[:, None]  # [n_a, C]
    var = (total + k * per_a[None]) / (count + k)[..., None]
    return np.maximum(var, floor).astype(np.float32)


def save_spread(path: str | Path, var: np.ndarray) -> Path:
    """Atomic .npz (no pickle) of var [O, A, C] with a JSON header."""
    meta = json.dumps({"format_version": FORMAT_VERSION, "prior_rows": PRIOR_ROWS,
                       "var_floor": VAR_FLOOR})  # fmt: skip
    return write_npz(path, True, var=np.asarray(var, np.float32), meta=np.array(meta))


def load_spread(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray | None:
    """var [O, A, C] saved by save_spread, None when there is no such file (an agent saved before
    it had one); with `shape`, its (O, A) must be that. SpreadError on a damaged or foreign file."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            meta, var = json.loads(str(f["meta"])), f["var"]
    except Exception as exc:  # zip/zlib/key errors of a damaged file
        raise SpreadError(f"{path}: corrupt or not an effect spread ({exc})") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise SpreadError(
            f"{path}: spread format {meta.get('format_version')} is not {FORMAT_VERSION}"
        )
    if var.ndim != 3 or (shape is not None and var.shape[:2] != tuple(shape)):
        raise SpreadError(f"{path}: spread of shape {list(var.shape)} does not fit {shape}")
    if not (np.isfinite(var).all() and (var > 0).all()):
        raise SpreadError(f"{path}: spread holds non-positive or non-finite variances")
    return var
