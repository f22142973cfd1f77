"""Per-channel normalisation statistics whose floors are set in the data's own units.

A channel that hardly varies in the data (a wrist joint the primitives never turn, a sensor that
reads the same value) must not be scaled by its own tiny spread: an input a few micro-radians off
the data, such as a start pose written to four decimals, would then sit several standard
deviations away. Every normaliser divides by at least the channel's floor, a size below which
differences are noise for that quantity.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# joint trajectories [.., 7]: six arm joints (rad), then the gripper half-opening (m)
ACTION_FLOOR = (0.01,) * 6 + (0.001,)
# effects [.., 7]: position change (m), wrist force change (N), contact-fraction change
EFFECT_FLOOR = (0.001,) * 3 + (0.1,) * 3 + (0.01,)
POSITION_FLOOR = (0.001,) * 3  # object positions (m)


def mean_std(x: np.ndarray, floor) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and standard deviation of x [..., C] (float32 [C] each), the deviation
    raised to `floor` [C] where the data spread less."""
    x = np.asarray(x)
    flat = x.reshape(-1, x.shape[-1]).astype(np.float64)
    floor = np.broadcast_to(np.asarray(floor, np.float64), flat.shape[-1:])
    return flat.mean(0).astype(np.float32), np.maximum(flat.std(0), floor).astype(np.float32)


def limits(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel minimum and maximum of x [..., C] (float32 [C] each)."""
    flat = np.asarray(x, np.float64).reshape(-1, np.asarray(x).shape[-1])
    return flat.min(0).astype(np.float32), flat.max(0).astype(np.float32)


def to_unit(x, lo, hi, floor):
    """x [..., C] -> [-1, 1] per channel over [lo, hi]; a channel narrower than its floor [C] is
    centred and scaled by the floor instead, so nearby values stay near 0."""
    centre, half = (np.asarray(lo) + hi) / 2, np.maximum(np.asarray(hi) - lo, floor) / 2
    return (np.asarray(x) - centre) / half


def from_unit(u, lo, hi, floor):
    """Inverse of to_unit."""
    centre, half = (np.asarray(lo) + hi) / 2, np.maximum(np.asarray(hi) - lo, floor) / 2
    return np.asarray(u) * half + centre


@dataclasses.dataclass(frozen=True)
class Stats:
    """Base of the normalisers' frozen dataclasses: each field an array [C] (float32 once loaded)
    or a float, saved as JSON lists and numbers (norm.json, agent.json)."""

    def to_dict(self) -> dict:
        return {
            f.name: np.asarray(getattr(self, f.name)).tolist() for f in dataclasses.fields(self)
        }

    @classmethod
    def from_dict(cls, d: dict):
        floats = {f.name for f in dataclasses.fields(cls) if f.type in (float, "float")}
        return cls(
            **{k: float(v) if k in floats else np.asarray(v, np.float32) for k, v in d.items()}
        )
