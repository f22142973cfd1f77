"""Diffusion Policy data and host handle: [-1, 1] normalisation, conditions, jitted sampling.

Training pairs (the dataset has no goals): each exploration interaction's joint trajectory is the
demonstration for the goal "where that interaction left the object", its final recorded position
`positions[:, -1]`, with the condition [CNN(depth before it), p_0 = init_pos, goal]. Actions and
positions are mapped to [-1, 1] per channel from the training rows' min and max (the reference's
LinearNormalizer, mode "limits"; one normaliser for p_0 and goal so they share a frame); the
depth image is standardised by its training mean and std.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from symjax.baselines.dp_schedule import alphas_cumprod, inference_timesteps, sample
from symjax.config import DiffusionConfig
from symjax.data.dataset import Dataset, DatasetError
from symjax.data.norm import ACTION_FLOOR, POSITION_FLOOR, from_unit, limits, to_unit

REQUIRED = ("depth", "actions", "positions", "init_pos")


@dataclasses.dataclass(frozen=True)
class DPNorm:
    """Normalisation statistics of the training rows, saved next to the checkpoint."""

    action_min: np.ndarray  # [7]
    action_max: np.ndarray
    pos_min: np.ndarray  # [3], over p_0 and goals together
    pos_max: np.ndarray
    depth_mean: float
    depth_std: float

    @classmethod
    def fit(cls, ds: Dataset, rows: np.ndarray) -> DPNorm:
        a = ds.arrays
        pos = np.concatenate([a["init_pos"][rows], a["positions"][rows, -1]])
        d = np.asarray(a["depth"][rows], np.float64)
        return cls(
            *limits(a["actions"][rows]), *limits(pos), float(d.mean()), float(max(d.std(), 1e-3))
        )

    def to_dict(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> DPNorm:
        arr = {k: np.asarray(v, np.float32) for k, v in d.items() if not k.startswith("depth")}
        return cls(**arr, depth_mean=float(d["depth_mean"]), depth_std=float(d["depth_std"]))

    def lowdim(self, p0, goal) -> np.ndarray:
        """[p_0, goal] normalised, [..., 6] float32."""
        parts = [
            to_unit(np.asarray(x, np.float32), self.pos_min, self.pos_max, POSITION_FLOOR)
            for x in (p0, goal)
        ]
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def depth(self, depth) -> np.ndarray:
        return ((np.asarray(depth, np.float32) - self.depth_mean) / self.depth_std).astype(
            np.float32
        )


def check_dataset(ds: Dataset) -> None:
    missing = [k for k in REQUIRED if k not in ds.arrays]
    if missing:
        raise DatasetError(f"diffusion policy: the dataset lacks array(s) {', '.join(missing)}")
    if ds.arrays["actions"].ndim != 3 or ds.arrays["actions"].shape[-1] != 7:
        raise DatasetError(f"actions must be [N, T, 7], got {ds.arrays['actions'].shape}")


def dp_inputs(ds: Dataset, rows: np.ndarray, norm: DPNorm) -> dict[str, np.ndarray]:
    """Training arrays of rows: depth [N, 64, 64] standardised, actions [N, T, 7] in [-1, 1],
    lowdim [N, 6] = [p_0, goal] in [-1, 1]."""
    a = ds.arrays
    return {
        "depth": norm.depth(a["depth"][rows]),
        "actions": to_unit(
            a["actions"][rows], norm.action_min, norm.action_max, ACTION_FLOOR
        ).astype(np.float32),
        "lowdim": norm.lowdim(a["init_pos"][rows], a["positions"][rows, -1]),
    }


@functools.partial(jax.jit, static_argnums=(0, 6, 7, 8, 9, 10))
def _sample(graphdef, params, rest, depth, lowdim, key, T, n_train, timesteps, sampler, clip):
    model = nnx.merge(graphdef, params, rest)

    def eps_fn(x, t):
        return model(x, t, depth, lowdim)

    acp = jnp.asarray(alphas_cumprod(n_train))
    return sample(eps_fn, key, (depth.shape[0], T, 7), acp, np.asarray(timesteps), sampler, clip)


@dataclasses.dataclass
class Policy:
    """A trained Diffusion Policy (EMA weights) with its normalisation."""

    graphdef: nnx.GraphDef
    params: nnx.State  # the EMA weights, used for sampling as in the reference
    rest: nnx.State
    norm: DPNorm
    cfg: DiffusionConfig
    T: int

    def sample(self, depth, p0, goal, key: jax.Array, ctrl_range=None) -> np.ndarray:
        """Joint trajectories [B, T, 7] (rad, gripper m) for depth [B, 64, 64] (m), object
        positions p0 [B, 3] and goals [B, 3] (m), with the config's sampler and step count;
        clipped to the training range and, when given, to ctrl_range [7, 2] (joint limits,
        gripper range)."""
        c = self.cfg
        ts = tuple(int(t) for t in inference_timesteps(c.train_steps, c.inference_steps))
        depth, lowdim = self.norm.depth(depth), self.norm.lowdim(p0, goal)
        B = depth.shape[0]
        pad = (
            (0, (1 << max(B - 1, 0).bit_length()) - B),
        )  # batch sizes in powers of 2: few compiles
        u = _sample(
            self.graphdef,
            self.params,
            self.rest,
            jnp.asarray(np.pad(depth, pad + ((0, 0), (0, 0)), mode="edge")),
            jnp.asarray(np.pad(lowdim, pad + ((0, 0),), mode="edge")),
            key,
            self.T,
            c.train_steps,
            ts,
            c.sampler,
            c.clip_sample,
        )
        u = np.clip(np.asarray(u)[:B], -1.0, 1.0)
        lo, hi = self.norm.action_min, self.norm.action_max
        traj = np.clip(from_unit(u, lo, hi, ACTION_FLOOR), lo, hi).astype(np.float32)
        if ctrl_range is not None:
            r = np.asarray(ctrl_range, np.float32)
            traj = np.clip(traj, r[:, 0], r[:, 1])
        return traj
