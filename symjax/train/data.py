"""Training data: stratified held-out split, standardisation statistics, device arrays."""

from __future__ import annotations

import dataclasses

import numpy as np

from symjax.data.dataset import Dataset, DatasetError
from symjax.data.norm import ACTION_FLOOR, EFFECT_FLOOR, Stats, mean_std


@dataclasses.dataclass(frozen=True)
class Norm(Stats):
    """Per-channel standardisation of effects and actions, from the training rows only."""

    effect_mean: np.ndarray  # [7]
    effect_std: np.ndarray
    action_mean: np.ndarray  # [7]
    action_std: np.ndarray

    @classmethod
    def fit(cls, effects: np.ndarray, actions: np.ndarray) -> Norm:
        return cls(*mean_std(effects, EFFECT_FLOOR), *mean_std(actions, ACTION_FLOOR))


def stratified_split(objects: np.ndarray, n_test: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (rest, test): test has n_test rows with each object's share of the data."""
    n = len(objects)
    if not 0 < n_test < n:
        raise DatasetError(
            f"test size {n_test} must be between 1 and {n - 1} (dataset has {n} rows)"
        )
    rng = np.random.default_rng(seed)
    test = []
    labels, counts = np.unique(objects, return_counts=True)
    quota = np.floor(counts / n * n_test).astype(int)
    for i in np.argsort(-(counts / n * n_test - quota))[: n_test - quota.sum()]:
        quota[i] += 1  # largest remainders
    for lab, q in zip(labels, quota, strict=True):
        rows = np.nonzero(objects == lab)[0]
        test.append(rng.choice(rows, size=min(q, len(rows) - 1), replace=False))
    test = np.sort(np.concatenate(test))
    rest = np.setdiff1d(np.arange(n), test)
    return rest, test


@dataclasses.dataclass(frozen=True)
class Splits:
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


def make_splits(ds: Dataset, test_size: int, val_fraction: float, seed: int) -> Splits:
    objects = ds.arrays["object"]
    rest, test = stratified_split(objects, test_size, seed)
    n_val = max(1, int(round(val_fraction * len(rest))))
    tr, va = stratified_split(objects[rest], n_val, seed + 1)
    return Splits(rest[tr], rest[va], test)


def model_inputs(ds: Dataset, idx: np.ndarray, norm: Norm) -> dict[str, np.ndarray]:
    """depth, standardised actions and effects of rows idx (host arrays, float32)."""
    a = ds.arrays
    return {
        "depth": a["depth"][idx],
        "actions": (a["actions"][idx] - norm.action_mean) / norm.action_std,
        "effects": (a["effects"][idx] - norm.effect_mean) / norm.effect_std,
    }
