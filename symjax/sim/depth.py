"""Object-centred top-down depth images by ray casting: C `mj_multiRay` on the host, `mjx.ray` in
JAX."""

from __future__ import annotations

import mujoco
import numpy as np

from symjax.sim.scene import OBJECT_GROUP, TABLE_GROUP, Scene

GEOMGROUP = tuple(int(g in (OBJECT_GROUP, TABLE_GROUP)) for g in range(6))


def ray_directions(size: int, fovy_deg: float) -> np.ndarray:
    """Unit pinhole ray directions [size*size, 3] of a camera looking straight down
    (row = +x... -x).

    Image rows run along world -x (far to near from the robot), columns along world -y, as a camera
    above the table facing down with its top edge away from the robot would see it.
    """
    half = np.tan(np.deg2rad(fovy_deg) / 2)
    c = (np.arange(size) + 0.5) / size * 2 - 1
    v, u = np.meshgrid(c * half, c * half, indexing="ij")
    dirs = np.stack([-v, -u, -np.ones_like(u)], axis=-1).reshape(-1, 3)
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def depth_image(
    scene: Scene, d: mujoco.MjData, centre: np.ndarray, height: float, size: int, fovy: float
) -> np.ndarray:
    """[size, size] float32 depth (m, along the optical axis) from a camera `height` above
    centre's xy.

    d must hold the scene's kinematics (mj_kinematics or mj_forward done). No hit reads as
    `height`+1.
    """
    dirs = ray_directions(size, fovy)
    pnt = np.array([centre[0], centre[1], height], dtype=np.float64)
    geomid = np.zeros(len(dirs), np.int32)
    dist = np.zeros(len(dirs), np.float64)
    mujoco.mj_multiRay(
        scene.m,
        d,
        pnt,
        dirs.reshape(-1),
        np.array(GEOMGROUP, np.uint8),
        1,
        -1,
        geomid,
        dist,
        None,
        len(dirs),
        10.0,
    )
    depth = np.where(dist >= 0, dist * -dirs[:, 2], height + 1.0)
    return depth.reshape(size, size).astype(np.float32)


def depth_images(
    scene: Scene, qpos: np.ndarray, height: float, size: int, fovy: float
) -> np.ndarray:
    """Depth images [B, size, size] for the object positions in qpos [B, nq]."""
    d = mujoco.MjData(scene.m)
    out = np.empty((len(qpos), size, size), np.float32)
    for i, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(scene.m, d)
        out[i] = depth_image(scene, d, q[scene.obj_qpos : scene.obj_qpos + 3], height, size, fovy)
    return out
