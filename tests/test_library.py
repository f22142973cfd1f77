"""Effect library: shape, support mask, save/load round trip, errors."""

import numpy as np
import pytest

from symjax.library import EffectLibrary, LibraryError, support_counts


def test_support_counts_and_mask():
    c = support_counts(np.array([0, 0, 1, 1, 1]), np.array([2, 2, 0, 0, 3]), 1, 2)
    np.testing.assert_array_equal(c, [[0, 0, 2, 0], [2, 0, 0, 1]])
    lib = EffectLibrary(np.zeros((2, 4, 5, 3), np.float32), c, threshold=2)
    np.testing.assert_array_equal(lib.allowed(1), [True, False, False, False])
    assert lib.T == 5 and lib.for_object(0).shape == (4, 5, 3)


def test_an_object_symbol_no_training_row_carries_plans_with_the_actions_in_use():
    c = np.array([[0, 2, 1, 0], [0, 0, 0, 0], [1, 1, 0, 0]])
    lib = EffectLibrary(np.zeros((3, 4, 5, 3), np.float32), c, threshold=2)
    assert lib.seen(0) and not lib.seen(1)
    np.testing.assert_array_equal(lib.allowed(0), [False, True, False, False])
    np.testing.assert_array_equal(lib.allowed(1), [False, True, False, False])  # 0+0+1, 2+0+1, ...
    np.testing.assert_array_equal(lib.allowed(2), [False, False, False, False])


def test_round_trip_and_bad_files(tmp_path):
    rng = np.random.default_rng(0)
    lib = EffectLibrary(
        rng.normal(size=(8, 32, 6, 3)).astype(np.float32), rng.integers(0, 9, (8, 32)), threshold=3
    )
    path = lib.save(tmp_path / "lib.npz")
    back = EffectLibrary.load(path)
    np.testing.assert_array_equal(back.E, lib.E)
    np.testing.assert_array_equal(back.support, lib.support)
    assert back.threshold == 3 and not list(tmp_path.glob("*.tmp*"))
    with pytest.raises(LibraryError, match="no such"):
        EffectLibrary.load(tmp_path / "missing.npz")
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(LibraryError, match="corrupt"):
        EffectLibrary.load(path)
    with pytest.raises(LibraryError, match="NaN"):
        EffectLibrary(np.full((1, 2, 3, 3), np.nan), np.zeros((1, 2), int), 1)
    with pytest.raises(LibraryError, match="must be"):
        EffectLibrary(np.zeros((1, 2, 3, 2)), np.zeros((1, 2), int), 1)


def test_library_from_a_trained_debug_model(tmp_path, debug_cfg):
    import dataclasses

    from symjax.data.collect import collect
    from symjax.data.dataset import load_dataset
    from symjax.library import library_from_symbols
    from symjax.train.evaluate import symbols
    from symjax.train.loop import train_variant

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    collect(cfg, tmp_path / "ds", progress=False)
    ds = load_dataset(tmp_path / "ds")
    tr = train_variant(cfg, ds, "ours", tmp_path / "tr", seeds=(0,), progress=False)
    lib = library_from_symbols(tr, *symbols(tr, ds, tr.splits.train), threshold=1)
    assert lib.E.shape == (2**cfg.model.s_o, 2**cfg.model.s_a, cfg.sim.T, 3)
    assert lib.support.sum() == len(tr.splits.train)
    # the library holds what the decoder predicts for a training row's symbols
    zo, za = symbols(tr, ds, tr.splits.train[:1])
    pred, _, _ = tr.predict(
        ds.arrays["depth"][tr.splits.train[:1]], ds.arrays["actions"][tr.splits.train[:1]]
    )
    np.testing.assert_allclose(lib.E[zo[0], za[0]], pred[0, 0, :, :3], atol=1e-5)


def test_the_spread_in_metres_and_the_penalty_it_gives_each_action():
    from symjax.library import EffectLibrary, LibraryError, spread_distance

    var = np.ones((2, 3, 7))
    var[1, 2, :3] = [4.0, 0.0, 0.0]  # std 2 along x only
    std = np.array([0.03, 0.04, 0.12, 5.0, 5.0, 5.0, 0.5])
    d = spread_distance(var, std)
    assert d.shape == (2, 3)
    assert d[0, 0] == pytest.approx(0.13)  # sqrt(0.03^2 + 0.04^2 + 0.12^2)
    assert d[1, 2] == pytest.approx(0.06)
    E = np.zeros((2, 3, 4, 3), np.float32)
    lib = EffectLibrary(E, np.ones((2, 3), int), 1, d)
    assert lib.penalty(1, 0.5) == pytest.approx((0.065, 0.065, 0.03))
    assert lib.penalty(1, 0.0) == ()
    assert EffectLibrary(E, np.ones((2, 3), int), 1).penalty(1, 1.0) == ()  # spread not known
    with pytest.raises(LibraryError, match=r"spread must be \[O=2, A=3\]"):
        EffectLibrary(E, np.ones((2, 3), int), 1, d[:, :2])
