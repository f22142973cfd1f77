"""Diffusion Policy training windows: (observation, action chunk) pairs cut from every time step.

A window of interaction r starting at control point k (0 <= k < T) holds, as the reference's
SequenceSampler with n_obs_steps = To and horizon H would cut it:
- the observation: the object's positions[r, k-To+1 .. k] and the joint commands
  actions[r, k-To+1 .. k] (the commands executed so far; the first row repeated where the window
  reaches before t = 0, the reference's pad_before), the goal (the interaction's final position,
  its hindsight goal) and the depth image;
- the target: actions[r, k .. k+H-1], the last row repeated past t = T-1 (pad_after).
At control point k the policy executes target rows To-1 .. To-1+n_act-1, i.e. commands k+1 .. ,
as the reference executes action_pred[:, To-1 : To-1+n_action_steps].

Every start k in 0..T-1 is a window (the reference's sampler keeps only windows with at least
H - n_act + 1 real target rows: here execution runs ceil(T / n_act) whole chunks, whose last
observations lie that close to the end). The dataset holds one depth
image per interaction, the one before it (t = 0): every window of an interaction gets that image.
"""

from __future__ import annotations

import numpy as np


def window_indices(T: int, n_obs: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Time indices of every window: obs_idx [T, n_obs] (k-n_obs+1 .. k, clipped at 0) and
    act_idx [T, horizon] (k .. k+horizon-1, clipped at T-1), int32, row k = start k."""
    k = np.arange(T)[:, None]
    obs = np.clip(k + np.arange(1 - n_obs, 1)[None], 0, T - 1)
    act = np.clip(k + np.arange(horizon)[None], 0, T - 1)
    return obs.astype(np.int32), act.astype(np.int32)


def obs_lowdim(pos, cmd, goal, xp=np):
    """The low-dimensional observation [B, 3 n_obs + 7 n_obs + 3] = [positions flattened,
    commands flattened, goal] from pos [B, n_obs, 3], cmd [B, n_obs, 7], goal [B, 3] (all
    normalised)."""
    B = pos.shape[0]
    return xp.concatenate([pos.reshape(B, -1), cmd.reshape(B, -1), goal], axis=-1)


def lowdim_size(n_obs: int) -> int:
    return 10 * n_obs + 3


def gather_windows(data: dict, rows, ks, obs_idx, act_idx, xp=np) -> dict:
    """The windows (rows[i], ks[i]) of the normalised arrays data = {depth [N, 64, 64]
    (optional: a low-dim policy's data has none), actions [N, T, 7], positions [N, T, 3],
    goal [N, 3]} -> {depth [B, 64, 64] (when data has it), lowdim [B, 10 n_obs + 3],
    actions [B, H, 7]}. rows, ks [B] int; works on numpy or jax arrays (xp), so the jitted train
    step gathers its batch on the device."""
    o, a = obs_idx[ks], act_idx[ks]  # [B, n_obs], [B, H]
    r = rows[:, None]
    pos, cmd = data["positions"][r, o], data["actions"][r, o]
    out = {
        "lowdim": obs_lowdim(pos, cmd, data["goal"][rows], xp),
        "actions": data["actions"][r, a],
    }
    if "depth" in data:
        out["depth"] = data["depth"][rows]
    return out
