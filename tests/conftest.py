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


def pick(plan, primitive: int) -> int:
    """Index of the first planned interaction with this primitive."""
    return int(np.nonzero(plan["primitive"] == primitive)[0][0])
