"""Sensor readings at control points -> object positions, wrist force, contact, and effects
[T, 7]."""

from __future__ import annotations

import numpy as np

from symjax.sim.scene import Scene


def readings(
    scene: Scene, sensordata: np.ndarray, contact_threshold: float
) -> dict[str, np.ndarray]:
    """sensordata [..., T, ns] -> positions [..., T, 3] (m), force [..., T, 3] (N, wrist site
    frame), contact [..., T, 1]: the fraction of finger pads whose inner face touches something
    (0, 0.5, 1)."""
    touch = np.concatenate(
        [scene.sensor(sensordata, "touch_left"), scene.sensor(sensordata, "touch_right")], axis=-1
    )
    contact = (touch > contact_threshold).mean(axis=-1, keepdims=True)
    return {
        "positions": scene.sensor(sensordata, "object_pos").astype(np.float32),
        "force": scene.sensor(sensordata, "wrist_force").astype(np.float32),
        "contact": contact.astype(np.float32),
    }


def effects(r: dict[str, np.ndarray]) -> np.ndarray:
    """The paper's effect trajectory relative to the first control point: [..., T, 7] = dp, df,
    dc."""
    x = np.concatenate([r["positions"], r["force"], r["contact"]], axis=-1)
    return (x - x[..., :1, :]).astype(np.float32)
