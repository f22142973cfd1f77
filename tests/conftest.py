"""Test setup: JAX on the CPU before anything imports it; shared small fixtures."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def debug_cfg():
    from symjax.config import get_config

    return get_config("debug")


@pytest.fixture(scope="session")
def sim_cfg(debug_cfg):
    return debug_cfg.sim


@pytest.fixture(scope="session")
def debug_run(tmp_path_factory, debug_cfg):
    """(cfg, root, dataset, agent): a debug dataset (cpu backend) in root/ds and its agent trained
    in root/t2, shared by the planning, few-shot and bench tests (later users resume it)."""
    import dataclasses

    from symjax.act.agent import train_agent
    from symjax.data.collect import collect

    cfg = dataclasses.replace(
        debug_cfg,
        collect=dataclasses.replace(debug_cfg.collect, backend="cpu"),
        plan=dataclasses.replace(debug_cfg.plan, support_threshold=1),
    )
    root = tmp_path_factory.mktemp("debug_run")
    collect(cfg, root / "ds", progress=False)
    ds, agent = train_agent(cfg, root / "ds", root / "t2", progress=False)
    return cfg, root, ds, agent


def pick(plan, primitive: int) -> int:
    """Index of the first planned interaction with this primitive."""
    return int(np.nonzero(plan["primitive"] == primitive)[0][0])
