"""The effect library E[2^s_o, 2^s_a, T, 3]: one decoder call over all symbol pairs + support."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from symjax.io import write_npz
from symjax.models.bottleneck import int_to_bits
from symjax.models.effect_net import EffectNet
from symjax.train.inference import Trained

FORMAT_VERSION = 1


class LibraryError(ValueError):
    """A library file that is missing, corrupt or inconsistent; the message says which."""


def decode_all(model: EffectNet, s_o: int, s_a: int) -> jax.Array:
    """Standardised effects [2^s_o, 2^s_a, T, 7] for every (z_o, z_a): one batched decoder call."""
    zo = int_to_bits(jnp.arange(2**s_o), s_o)
    za = int_to_bits(jnp.arange(2**s_a), s_a)
    zo_b = jnp.broadcast_to(zo[:, None, :], (2**s_o, 2**s_a, s_o))
    za_b = jnp.broadcast_to(za[None, :, :], (2**s_o, 2**s_a, s_a))
    return model.decode(zo_b, za_b)


def support_counts(z_o: np.ndarray, z_a: np.ndarray, s_o: int, s_a: int) -> np.ndarray:
    """How many training interactions fell on each (z_o, z_a): [2^s_o, 2^s_a] int."""
    counts = np.zeros((2**s_o, 2**s_a), np.int64)
    np.add.at(counts, (np.asarray(z_o), np.asarray(z_a)), 1)
    return counts


@dataclasses.dataclass(frozen=True)
class EffectLibrary:
    """Position effects E [O, A, T, 3] (m, relative to the object's position before the action) and
    support [O, A]; pairs below `threshold` interactions are not planned with."""

    E: np.ndarray
    support: np.ndarray
    threshold: int
    # [O, A] m: how far the recorded position effects of each pair lie from E (RMS over rows and
    # time; `spread_distance`); None: not known (a library on its own, an oracle's). Not saved
    # in library.npz: the agent attaches it from its effect spread.
    spread: np.ndarray | None = None

    def __post_init__(self):
        n_o, n_a = self.support.shape
        if self.E.ndim != 4 or self.E.shape[:2] != (n_o, n_a) or self.E.shape[3] != 3:
            raise LibraryError(f"E must be [O={n_o}, A={n_a}, T, 3], got {list(self.E.shape)}")
        if not np.isfinite(self.E).all():
            raise LibraryError("the effect library holds NaN or inf")
        if self.spread is not None and self.spread.shape != (n_o, n_a):
            raise LibraryError(f"spread must be [O={n_o}, A={n_a}], got {list(self.spread.shape)}")

    def penalty(self, z_o: int, weight: float) -> tuple[float, ...]:
        """Per action symbol, the step cost (m) A* adds for planning it on z_o: weight x its
        spread (PlanParams.action_penalty); () when weight is 0 or the spread is not known."""
        if weight == 0 or self.spread is None:
            return ()
        return tuple(float(weight * s) for s in self.spread[z_o])

    @property
    def T(self) -> int:
        return self.E.shape[2]

    def seen(self, z_o: int) -> bool:
        """Whether any training interaction carries object symbol z_o."""
        return bool(self.support[z_o].sum() > 0)

    def allowed(self, z_o: int) -> np.ndarray:
        """Action symbols [A] bool usable with object symbol z_o: those its training interactions
        used at least `threshold` times; for a z_o that none carries (a novel object's visual
        symbol), those used that often with any object, planned with the decoded E[z_o]."""
        row = self.support[z_o] if self.seen(z_o) else self.support.sum(axis=0)
        return row >= self.threshold

    def for_object(self, z_o: int) -> np.ndarray:
        """[A, T, 3] position effects of every action symbol on object symbol z_o."""
        return self.E[z_o]

    def save(self, path: str | Path) -> Path:
        """Atomic .npz (no pickle) with a JSON header."""
        meta = json.dumps({"format_version": FORMAT_VERSION, "threshold": self.threshold})
        return write_npz(
            path, True, E=self.E.astype(np.float32), support=self.support, meta=np.array(meta)
        )

    @classmethod
    def load(cls, path: str | Path) -> EffectLibrary:
        """Load without JAX; LibraryError on a missing, corrupt or foreign file."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as f:
                meta = json.loads(str(f["meta"]))
                E, support = f["E"], f["support"]
        except FileNotFoundError:
            raise LibraryError(f"{path}: no such effect library") from None
        except Exception as exc:  # zip/zlib/key errors of a damaged file
            raise LibraryError(f"{path}: corrupt or not an effect library ({exc})") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise LibraryError(
                f"{path}: library format {meta.get('format_version')} is not {FORMAT_VERSION}"
            )
        return cls(E, support, int(meta["threshold"]))


def spread_distance(var: np.ndarray, effect_std: np.ndarray) -> np.ndarray:
    """[O, A] m: the RMS distance of recorded position effects from the decoded ones, from the
    residual variances var [O, A, 7] in standardised units (`symjax.spread`) and the effects'
    std [7]."""
    std = np.asarray(effect_std, np.float64)[:3]
    return np.sqrt((np.asarray(var, np.float64)[..., :3] * std**2).sum(-1)).astype(np.float32)


def library_from_symbols(
    trained: Trained, z_o: np.ndarray, z_a: np.ndarray, threshold: int, seed_index: int = 0
) -> EffectLibrary:
    """The decoder over all symbol pairs (once, then to the host), support from the training
    symbols z_o [N], z_a [N] (ints) already computed by the caller."""
    s_o, s_a = trained.cfg.model.s_o, trained.cfg.model.s_a
    eff = np.asarray(jax.device_get(decode_all(trained.model(seed_index), s_o, s_a)))
    eff = eff * trained.norm.effect_std + trained.norm.effect_mean
    support = support_counts(z_o, z_a, s_o, s_a)
    return EffectLibrary(eff[..., :3].astype(np.float32), support, threshold)
