"""symjax.train.ckpt: checkpoints restore by leaf path onto this device, whatever spelled the
empty optimizer states, and a mismatch names its leaf."""

import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
import pytest

from symjax.train.ckpt import CheckpointError, restore


def _save(tmp_path, state):
    mgr = ocp.CheckpointManager(tmp_path / "ck")
    mgr.save(3, args=ocp.args.StandardSave(state))
    mgr.wait_until_finished()
    return mgr


def _adam_state(w):
    return optax.adam(1e-3).init({"w": w})  # (ScaleByAdamState, EmptyState)


def test_restore_matches_leaves_by_path_across_empty_state_spellings(tmp_path):
    w = jnp.arange(6.0).reshape(2, 3)
    opt = _adam_state(w)[0]._replace(mu={"w": w + 1}, count=jnp.asarray(5))
    # the writer spelled the second (empty) state as None, as the GPU machine's optax did
    mgr = _save(tmp_path, {"params": {"w": w}, "opt_state": (opt, None), "epoch": 7})
    template = {"params": {"w": w * 0}, "opt_state": _adam_state(w * 0), "epoch": 0}
    got = restore(mgr, 3, template)
    np.testing.assert_array_equal(got["params"]["w"], w)
    np.testing.assert_array_equal(got["opt_state"][0].mu["w"], w + 1)
    assert int(got["opt_state"][0].count) == 5
    assert isinstance(got["opt_state"][1], optax.EmptyState)
    assert got["epoch"] == 7 and isinstance(got["epoch"], int)
    only = restore(mgr, 3, {"params": {"w": w}})  # a subset of the keys
    assert set(only) == {"params"}


def test_restore_names_what_does_not_match(tmp_path):
    w = jnp.zeros((2, 3))
    mgr = _save(tmp_path, {"params": {"w": w}})
    with pytest.raises(CheckpointError, match=r"'w' is \[2, 3\] in the checkpoint, \[4\] here"):
        restore(mgr, 3, {"params": {"w": jnp.zeros(4)}})
    with pytest.raises(CheckpointError, match="has no 'b'"):
        restore(mgr, 3, {"params": {"w": w, "b": w}})
    with pytest.raises(CheckpointError, match="lacks"):
        restore(mgr, 3, {"params": {"w": w}, "opt_state": ()})
