"""Run by tests/test_sharding.py in a fresh process with fake CPU devices: each job on 1 and on N
devices, results to an npz (key suffix _1 / _N). `python tests/sharded_worker.py JOB OUT N ...`"""

import dataclasses
import json
import sys
from pathlib import Path

import jax
import mujoco
import numpy as np

from symjax.config import get_config
from symjax.data.dataset import Dataset
from symjax.sharding import make_mesh

# a free ball on a floor and 8 position-controlled sliders (the engines expand the 7 control
# channels to 8 actuators): MJX contact and solver code at a fraction of the scene's compile time
TOY_XML = """
<mujoco><option timestep="0.01"/><worldbody>
  <geom type="plane" size="2 2 .1"/>
  <body name="ball" pos="0 0 .06"><freejoint/><geom type="sphere" size=".05" mass=".2"/></body>
  <body pos="0 0 .5">{sliders}</body>
</worldbody><actuator>{actuators}</actuator>
<sensor><framepos objtype="body" objname="ball"/></sensor></mujoco>
"""


def toy_scene():
    sliders = "".join(
        f'<body><joint name="j{i}" type="slide" axis="1 0 0"/><geom size=".01" mass=".1" '
        f'contype="0" conaffinity="0"/></body>'
        for i in range(8)
    )
    acts = "".join(f'<position joint="j{i}" kp="10"/>' for i in range(8))
    m = mujoco.MjModel.from_xml_string(TOY_XML.format(sliders=sliders, actuators=acts))
    return type("ToyScene", (), {"m": m, "name": "toy"})()


def mjx_toy(n: int) -> dict:
    """MjxEngine.run of 5 rows (over 4 devices: padded to 8, un-padded after)."""
    from symjax.sim.backends import MjxEngine

    scene = toy_scene()
    rng = np.random.default_rng(0)
    B, T = 5, 6
    qpos = np.tile(scene.m.qpos0, (B, 1))
    qpos[:, 0:2] = rng.uniform(-0.1, 0.1, (B, 2))
    qpos[:, 2] = rng.uniform(0.04, 0.08, B)  # some rows start in the floor, some above it
    qpos[:, 3:7] = np.array([0.9, 0.3, 0.3, 0.0]) / np.linalg.norm([0.9, 0.3, 0.3, 0.0])
    ctrl = rng.uniform(-0.2, 0.2, (B, T, 7)).astype(np.float32)
    res = {}
    for k in (1, n):
        r = MjxEngine(scene, 3, make_mesh(k)).run(qpos, ctrl)
        res |= {f"mjx_{f}_{k}": getattr(r, f) for f in ("sensordata", "qpos", "qvel")}
    return res


def synthetic_dataset(T: int, n: int = 24) -> Dataset:
    """Random rows of the dataset schema: training does not care whether they are physical."""
    rng = np.random.default_rng(0)
    arrays = {
        "depth": rng.uniform(0, 0.1, (n, 64, 64)).astype(np.float32),
        "actions": rng.normal(size=(n, T, 7)).astype(np.float32),
        "effects": rng.normal(size=(n, T, 7)).astype(np.float32),
        "object": np.arange(n, dtype=np.int32) % 2,
    }
    return Dataset({"T": T, "objects": ["cube", "block_x"]}, arrays)


def train(work: Path, n: int, what: tuple[str, ...], mode: str, batch_size: int) -> dict:
    """what: effect (train_variant: 2 seeds side by side, checkpoints, validation) and/or cnmp
    (train_cnmp), on the debug preset with this epoch mode and minibatch size, on 1 and on n
    devices; files under `work`."""
    from symjax.train.cnmp_loop import train_cnmp
    from symjax.train.loop import train_variant

    cfg = get_config("debug")
    cfg = dataclasses.replace(
        cfg,
        sim=dataclasses.replace(cfg.sim, T=10),
        train=dataclasses.replace(cfg.train, epoch_mode=mode, batch_size=batch_size),
        cnmp=dataclasses.replace(cfg.cnmp, batch_size=batch_size),
    )
    ds = synthetic_dataset(cfg.sim.T)
    gammas = np.random.default_rng(1).uniform(size=(ds.n, cfg.model.s_a + cfg.model.s_o + 3))

    def fit(name, c, where):
        if name == "effect":
            return train_variant(c, ds, "ours", where, progress=False).params
        return train_cnmp(c, ds.arrays["actions"], gammas, where, progress=False).params

    res = {}
    for k in (1, n):
        for name in what:
            where = work / f"{name}{k}"
            params = fit(name, dataclasses.replace(cfg, devices=k), where)
            lines = [json.loads(s) for s in (where / "metrics.jsonl").read_text().splitlines()]
            key = "train_loss" if name == "effect" else "train_nll"
            res[f"{name}_loss_{k}"] = np.asarray([s[key] for s in lines])
            res[f"{name}_replicated_{k}"] = np.asarray(
                all(x.sharding.is_fully_replicated for x in jax.tree.leaves(params))
            )
            for i, x in enumerate(jax.tree.leaves(params)):
                res[f"{name}_param{i}_{k}"] = np.asarray(x)
    return res


if __name__ == "__main__":
    job, out, n = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
    assert jax.device_count() >= n, f"{jax.device_count()} devices: XLA_FLAGS not set?"
    if job == "fast":
        res = mjx_toy(n) | train(out.parent, n, ("cnmp",), "loop", 4)
    elif job == "train":
        res = train(out.parent, n, ("effect", "cnmp"), sys.argv[4], int(sys.argv[5]))
    else:
        raise SystemExit(f"unknown job {job}")
    np.savez(out, **res)
