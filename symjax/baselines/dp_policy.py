"""Diffusion Policy data and host handle: [-1, 1] normalisation, training arrays, jitted sampling.

Training windows (symjax.baselines.dp_windows; the dataset has no goals): each exploration
interaction's joint trajectory is the demonstration for the goal "where that interaction left the
object", its final recorded position `positions[:, -1]`. Joint commands (observed and predicted)
and object positions (observed and goals) are mapped to [-1, 1] per channel from the training
rows' min and max (the reference's LinearNormalizer, mode "limits"; one normaliser for all
positions so that the observations and the goal share a frame); the depth image is standardised
by its training mean and std.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from symjax.baselines.dp_schedule import alphas_cumprod, inference_timesteps, sample
from symjax.baselines.dp_windows import obs_lowdim
from symjax.config import DiffusionConfig
from symjax.data.dataset import Dataset, DatasetError
from symjax.data.norm import ACTION_FLOOR, POSITION_FLOOR, Stats, from_unit, limits, to_unit
from symjax.models.crop import center_crop

REQUIRED = ("depth", "actions", "positions")


@dataclasses.dataclass(frozen=True)
class DPNorm(Stats):
    """Normalisation statistics of the training rows, saved next to the checkpoint."""

    action_min: np.ndarray  # [7]
    action_max: np.ndarray
    pos_min: np.ndarray  # [3], over every recorded object position (goals among them)
    pos_max: np.ndarray
    depth_mean: float
    depth_std: float

    @classmethod
    def fit(cls, ds: Dataset, rows: np.ndarray) -> DPNorm:
        a = ds.arrays
        d = np.asarray(a["depth"][rows], np.float64)
        return cls(
            *limits(a["actions"][rows]),
            *limits(a["positions"][rows]),
            float(d.mean()),
            float(max(d.std(), 1e-3)),
        )

    def positions(self, x) -> np.ndarray:
        """Object positions [..., 3] (m) -> [-1, 1], float32."""
        u = to_unit(np.asarray(x, np.float32), self.pos_min, self.pos_max, POSITION_FLOOR)
        return u.astype(np.float32)

    def actions(self, x) -> np.ndarray:
        """Joint commands [..., 7] (rad, gripper m) -> [-1, 1], float32."""
        u = to_unit(np.asarray(x, np.float32), self.action_min, self.action_max, ACTION_FLOOR)
        return u.astype(np.float32)

    def depth(self, depth) -> np.ndarray:
        return ((np.asarray(depth, np.float32) - self.depth_mean) / self.depth_std).astype(
            np.float32
        )


def check_dataset(ds: Dataset) -> None:
    missing = [k for k in REQUIRED if k not in ds.arrays]
    if missing:
        raise DatasetError(f"diffusion policy: the dataset lacks array(s) {', '.join(missing)}")
    a = ds.arrays
    if a["actions"].ndim != 3 or a["actions"].shape[-1] != 7:
        raise DatasetError(f"actions must be [N, T, 7], got {a['actions'].shape}")
    if a["positions"].shape != a["actions"].shape[:2] + (3,):
        raise DatasetError(
            f"positions must be [N, T, 3] like actions, got {a['positions'].shape} for "
            f"actions {a['actions'].shape}"
        )


def dp_arrays(
    ds: Dataset, rows: np.ndarray, norm: DPNorm, depth: bool = True
) -> dict[str, np.ndarray]:
    """Normalised arrays of rows that training windows are cut from: depth [N, 64, 64]
    (standardised; only when `depth`), actions [N, T, 7], positions [N, T, 3] and goal [N, 3] =
    positions[:, -1] (in [-1, 1])."""
    a = ds.arrays
    pos = norm.positions(a["positions"][rows])
    out = {
        "actions": norm.actions(a["actions"][rows]),
        "positions": pos,
        "goal": pos[:, -1].copy(),
    }
    if depth:
        out["depth"] = norm.depth(a["depth"][rows])
    return out


@functools.partial(jax.jit, static_argnums=(0, 6, 7, 8, 9, 10, 11))
def _sample(graphdef, params, rest, depth, lowdim, key, H, crop, n_train, timesteps, sampler, clip):
    model = nnx.merge(graphdef, params, rest)
    image = None if depth is None else center_crop(depth, crop)
    cond = model.condition(image, lowdim)  # once, for every denoising step

    def eps_fn(x, t):
        return model(x, t, cond)

    acp = jnp.asarray(alphas_cumprod(n_train))
    return sample(eps_fn, key, (lowdim.shape[0], H, 7), acp, np.asarray(timesteps), sampler, clip)


@dataclasses.dataclass
class Policy:
    """A trained Diffusion Policy (EMA weights) with its normalisation."""

    graphdef: nnx.GraphDef
    params: nnx.State  # the EMA weights, used for sampling as in the reference
    rest: nnx.State
    norm: DPNorm
    cfg: DiffusionConfig

    def sample(self, depth, pos, cmd, goal, key: jax.Array, ctrl_range=None) -> np.ndarray:
        """Action chunks [B, H, 7] (rad, gripper m) for the observation: depth [B, 64, 64] (m;
        ignored, and may be None, for a low-dim policy), the object's positions pos
        [B, n_obs, 3] (m) and the joint commands cmd [B, n_obs, 7] at the last n_obs control
        points (oldest first), goals [B, 3] (m); with the config's sampler and step count;
        clipped to the training range and, when given, to ctrl_range [7, 2] (joint limits,
        gripper range)."""
        c, nm = self.cfg, self.norm
        ts = tuple(int(t) for t in inference_timesteps(c.train_steps, c.inference_steps))
        lowdim = obs_lowdim(nm.positions(pos), nm.actions(cmd), nm.positions(goal))
        B = lowdim.shape[0]
        n = 1 << max(B - 1, 0).bit_length()  # batch sizes in powers of 2: few compiles

        def pad(x):
            return np.pad(x, ((0, n - B),) + ((0, 0),) * (x.ndim - 1), mode="edge")

        u = _sample(
            self.graphdef,
            self.params,
            self.rest,
            jnp.asarray(pad(nm.depth(depth))) if c.obs == "image" else None,
            jnp.asarray(pad(lowdim.astype(np.float32))),
            key,
            c.horizon,
            c.crop_size,
            c.train_steps,
            ts,
            c.sampler,
            c.clip_sample,
        )
        u = np.clip(np.asarray(u)[:B], -1.0, 1.0)
        lo, hi = nm.action_min, nm.action_max
        traj = np.clip(from_unit(u, lo, hi, ACTION_FLOOR), lo, hi).astype(np.float32)
        if ctrl_range is not None:
            r = np.asarray(ctrl_range, np.float32)
            traj = np.clip(traj, r[:, 0], r[:, 1])
        return traj
