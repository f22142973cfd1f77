"""Trained networks at inference: the effect network's record (`Trained`: predict, symbols) and
the CNMP's (`Controller`), what the library, acting and few-shot use without the training loop."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from symjax.config import Config
from symjax.data.norm import ACTION_FLOOR, Stats, mean_std
from symjax.models.bottleneck import binarize, bits_to_int, int_to_bits
from symjax.models.cnmp import CNMP, N_JOINTS, gammas_from_symbols, generate
from symjax.models.effect_net import EffectNet
from symjax.sim.depth import depth_images
from symjax.sim.scene import build_scene
from symjax.train.data import Norm, Splits

VARIANTS = ("ours", "single_stage", "fully_connected")


def build_model(cfg: Config, variant: str, seed: int) -> EffectNet:
    """The effect network of `variant` (VARIANTS), initialised from `seed`."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}: choose one of {', '.join(VARIANTS)}")
    return EffectNet(
        cfg.model, cfg.sim.T, variant == "fully_connected", nnx.Rngs(seed), cfg.sim.depth_size
    )


def make_predict_fn(graphdef: nnx.GraphDef, chunk: int = 512):
    """-> predict(params, rest, depth, actions) -> (effects [N, T, 7] standardised, z_o, z_a) with
    deterministic (rounded) symbols, evaluated in chunks under lax.map to bound memory."""

    def predict(params, rest, depth, actions):
        model = nnx.merge(graphdef, params, rest)
        n = depth.shape[0]
        size = min(chunk, n)  # a small set is not padded up to a whole chunk
        pad = (-n) % size
        d = jnp.pad(depth, ((0, pad), (0, 0), (0, 0)), mode="edge").reshape(
            -1, size, *depth.shape[1:]
        )
        a = jnp.pad(actions, ((0, pad), (0, 0), (0, 0)), mode="edge").reshape(
            -1, size, *actions.shape[1:]
        )
        out = jax.lax.map(lambda xs: model(xs[0], xs[1]), (d, a))
        return jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:])[:n], out)

    return predict


@dataclasses.dataclass
class Trained:
    """A trained variant: one graphdef, params stacked over seeds, normalisation, splits (None
    for a loaded agent)."""

    cfg: Config
    variant: str
    seeds: tuple[int, ...]
    graphdef: nnx.GraphDef
    params: nnx.State  # leading axis = seed
    rest: nnx.State
    norm: Norm
    splits: Splits | None
    # each seed's best stage-2 validation loss (None for a loaded agent): the agent's seed is
    # the one with the lowest
    best_val: np.ndarray | None = None

    def model(self, i: int) -> EffectNet:
        return nnx.merge(self.graphdef, jax.tree.map(lambda x: x[i], self.params), self.rest)

    @functools.cached_property
    def _predict_fn(self):  # compiled once per Trained, not once per call
        return jax.jit(jax.vmap(make_predict_fn(self.graphdef), in_axes=(0, None, None, None)))

    @functools.cached_property
    def _action_fn(self):
        graphdef = self.graphdef

        def action_bits(params, rest, actions):
            return binarize(nnx.merge(graphdef, params, rest).action_encoder(actions))

        return jax.jit(action_bits)

    def action_symbols(self, actions_raw: np.ndarray, seed_index: int = 0, chunk: int = 512):
        """Integer z_a [N] of raw action trajectories [N, T, 7] through one seed's action
        encoder alone: what `predict` gives them, without a depth image."""
        a = (np.asarray(actions_raw, np.float32) - self.norm.action_mean) / self.norm.action_std
        params = jax.tree.map(lambda x: x[seed_index], self.params)
        bits = [self._action_fn(params, self.rest, jnp.asarray(a[lo : lo + chunk]))
                for lo in range(0, len(a), chunk)]  # fmt: skip
        return np.asarray(bits_to_int(jnp.concatenate(bits)))

    def predict(self, depth: np.ndarray, actions_raw: np.ndarray):
        """Effects in physical units [S, N, T, 7] and symbols z_o [S, N, s_o], z_a [S, N, s_a]."""
        fn = self._predict_fn
        a = (actions_raw - self.norm.action_mean) / self.norm.action_std
        e, zo, za = fn(self.params, self.rest, jnp.asarray(depth), jnp.asarray(a))
        e = np.asarray(e) * self.norm.effect_std + self.norm.effect_mean
        return e, np.asarray(zo), np.asarray(za)


def home_depth(cfg: Config, obj: str) -> np.ndarray:
    """The depth image [size, size] (m) of `obj` (name or MJCF path) at the table centre."""
    scene = build_scene(obj)
    return depth_images(
        scene,
        scene.home_qpos([0.65, 0.0])[None],
        cfg.sim.camera_height,
        cfg.sim.depth_size,
        cfg.sim.camera_fovy,
    )[0]


def visual_logits(trained: Trained, cfg: Config, objs, seed_index: int = 0) -> np.ndarray:
    """Object-encoder logits [len(objs), s_o] of each object's depth image at the table centre."""
    imgs = np.stack([home_depth(cfg, o) for o in objs])
    return np.asarray(trained.model(seed_index).object_encoder(jnp.asarray(imgs)))


def symbol_of_logits(logits: np.ndarray) -> np.ndarray:
    """Integer symbols [...] of logits [..., k]: bit = logit > 0, most significant first."""
    return np.asarray(bits_to_int(binarize(jnp.asarray(logits))))


def object_symbol(trained: Trained, obj: str, cfg: Config, seed_index: int = 0) -> int:
    """z_o of an object from its depth image through the trained object encoder (visual symbol)."""
    return int(symbol_of_logits(visual_logits(trained, cfg, [obj], seed_index))[0])


@dataclasses.dataclass(frozen=True)
class TrajNorm(Stats):
    """Per-joint standardisation of the demonstrated trajectories, from the training set."""

    mean: np.ndarray  # [7]
    std: np.ndarray  # [7]

    @classmethod
    def fit(cls, trajs: np.ndarray) -> TrajNorm:
        """trajs [N, T, 7] raw."""
        return cls(*mean_std(trajs, ACTION_FLOOR))

    def standardise(self, x: np.ndarray) -> np.ndarray:
        return ((np.asarray(x) - self.mean) / self.std).astype(np.float32)

    def raw(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) * self.std + self.mean).astype(np.float32)


@functools.partial(jax.jit, static_argnums=(0, 5))
def _generate(graphdef, params, rest, gamma, theta0, T):
    return generate(nnx.merge(graphdef, params, rest), gamma, theta0, T)


def _bits(z, k: int, name: str) -> np.ndarray:
    """Integer symbols [...] -> bits [..., k]; float arrays are taken as bits [..., k] already."""
    z = np.asarray(z)
    if np.issubdtype(z.dtype, np.integer):
        if np.any(z < 0) or np.any(z >= 2**k):
            raise ValueError(f"{name} symbols must lie in 0..{2**k - 1}, got {z}")
        return np.asarray(int_to_bits(z, k))
    if z.shape[-1:] != (k,):
        raise ValueError(f"{name} bits must have a last axis of {k}, got shape {z.shape}")
    return z.astype(np.float32)


@dataclasses.dataclass
class Controller:
    """A trained CNMP with its standardisation: symbols and a start pose -> joint trajectories."""

    graphdef: nnx.GraphDef
    params: nnx.State
    rest: nnx.State
    norm: TrajNorm
    T: int
    s_o: int
    s_a: int

    def model(self) -> CNMP:
        return nnx.merge(self.graphdef, self.params, self.rest)

    def generate(self, gamma, theta0_raw) -> tuple[np.ndarray, np.ndarray]:
        """gamma [..., G], theta0_raw [..., 7] -> (mean [..., T, 7], std [..., T, 7]) raw units.
        Batches run padded to a power of two, so that a few compiled sizes serve every call."""
        gamma, theta0 = np.asarray(gamma, np.float32), np.asarray(theta0_raw, np.float32)
        batch = np.broadcast_shapes(gamma.shape[:-1], theta0.shape[:-1])
        g = np.broadcast_to(gamma, batch + gamma.shape[-1:]).reshape(-1, gamma.shape[-1])
        th = np.broadcast_to(theta0, batch + (N_JOINTS,)).reshape(-1, N_JOINTS)
        n = len(g)
        if n == 0:
            empty = np.zeros(batch + (self.T, N_JOINTS), np.float32)
            return empty, empty
        pad = ((0, (1 << max(n - 1, 0).bit_length()) - n), (0, 0))
        mean, std = _generate(
            self.graphdef,
            self.params,
            self.rest,
            jnp.asarray(np.pad(g, pad, mode="edge")),
            jnp.asarray(self.norm.standardise(np.pad(th, pad, mode="edge"))),
            self.T,
        )
        shape = batch + (self.T, N_JOINTS)
        mean, std = np.asarray(mean)[:n].reshape(shape), np.asarray(std)[:n].reshape(shape)
        return self.norm.raw(mean), std * self.norm.std

    def trajectory(self, z_o, z_a, p0, theta0_raw) -> np.ndarray:
        """Mean joint trajectory [..., T, 7] (rad, gripper m) for object symbol z_o and action
        symbol z_a (ints [...] or bits [..., s_o] / [..., s_a]), object position p0 [..., 3] (m)
        and start pose theta0_raw [7] or [..., 7]; batch axes broadcast."""
        zo, za = _bits(z_o, self.s_o, "z_o"), _bits(z_a, self.s_a, "z_a")
        p0, theta0 = np.asarray(p0, np.float32), np.asarray(theta0_raw, np.float32)
        batch = np.broadcast_shapes(zo.shape[:-1], za.shape[:-1], p0.shape[:-1], theta0.shape[:-1])
        gamma = np.asarray(
            gammas_from_symbols(*(np.broadcast_to(x, batch + x.shape[-1:]) for x in (zo, za, p0)))
        )
        return self.generate(gamma, np.broadcast_to(theta0, batch + theta0.shape[-1:]))[0]
