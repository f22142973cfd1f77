"""Task 1 / Task 2 on one object: tests, object symbol, batched execution, errors and successes."""

from __future__ import annotations

import numpy as np

from symjax.config import Config
from symjax.execute import execute
from symjax.sim.backends import make_engine
from symjax.sim.depth import depth_images
from symjax.sim.scene import build_scene
from symjax.tasks import task1_tests, task2_tests


def object_symbol(trained, obj: str, cfg: Config, seed_index: int = 0) -> int:
    """z_o of an object from its depth image through the trained object encoder (visual symbol)."""
    import jax.numpy as jnp

    from symjax.models.bottleneck import binarize, bits_to_int

    scene = build_scene(obj)
    img = depth_images(
        scene,
        scene.home_qpos([0.65, 0.0])[None],
        cfg.sim.camera_height,
        cfg.sim.depth_size,
        cfg.sim.camera_fovy,
    )
    logits = trained.model(seed_index).object_encoder(jnp.asarray(img))
    return int(bits_to_int(binarize(logits))[0])


def run_task(
    cfg: Config,
    task: int,
    obj: str,
    z_o: int,
    library,
    controller,
    n: int,
    seed: int,
    backend: str = "auto",
) -> dict:
    """n seeded tests of `task` on `obj` planned with object symbol z_o. Task 1 -> errors_cm [n];
    Task 2 -> success [n] bool. Also the episodes, for reports and figures."""
    from symjax.tasks import stacked

    rest_z = build_scene(obj).rest_z
    tests = (task1_tests if task == 1 else task2_tests)(cfg, n, seed, rest_z)
    heights = [None] if task == 1 else sorted(set(tests.target_height.tolist()))
    episodes = [None] * n
    for h in heights:
        rows = np.arange(n) if h is None else np.nonzero(tests.target_height == h)[0]
        scene = build_scene(obj, h)
        engine = make_engine(scene, cfg.sim.n_sub, backend)
        try:
            qpos = np.stack(
                [
                    scene.home_qpos(tests.start[i], None if h is None else tests.target_xy[i])
                    for i in rows
                ]
            )
            eps = execute(cfg, scene, engine, controller, library, z_o, qpos, tests.goal[rows])
        finally:
            engine.close()
        for i, ep in zip(rows, eps, strict=True):
            episodes[i] = ep
    final = np.stack([ep.final for ep in episodes])
    out = {
        "task": task,
        "object": obj,
        "z_o": z_o,
        "episodes": episodes,
        "tests": tests,
        "replans": np.array([ep.replans for ep in episodes]),
    }
    if task == 1:
        out["errors_cm"] = 100 * np.linalg.norm(final - tests.goal, axis=1)
    else:
        out["success"] = stacked(final, tests, rest_z)
    return out
