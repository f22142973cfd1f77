"""Two-stage training: splits, checkpoints, resume equivalence, NaN stop, Table I end to end."""

import dataclasses
import json

import numpy as np
import pytest

from symjax.data.dataset import DatasetError, load_dataset
from symjax.train.data import stratified_split
from symjax.train.loop import TrainingError, stage_of, train_variant


@pytest.fixture(scope="module")
def ds_dir(tmp_path_factory, debug_cfg):
    from symjax.data.collect import collect

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    out = tmp_path_factory.mktemp("ds")
    collect(cfg, out, progress=False)
    return out


def test_stratified_split_keeps_object_shares():
    objects = np.repeat([0, 1, 2], [50, 30, 20])
    rest, test = stratified_split(objects, 10, seed=0)
    assert len(test) == 10 and len(np.intersect1d(rest, test)) == 0
    np.testing.assert_array_equal(np.bincount(objects[test]), [5, 3, 2])
    np.testing.assert_array_equal(stratified_split(objects, 10, 0)[1], test)  # seeded
    with pytest.raises(DatasetError, match="test size"):
        stratified_split(objects, 100, 0)


def test_stage_schedule(debug_cfg):
    assert stage_of(debug_cfg, "ours", 0) == 1 and stage_of(debug_cfg, "ours", 1) == 2
    assert stage_of(debug_cfg, "single_stage", 0) == 2


def test_stage_two_weighs_force_and_contact_by_its_weight(debug_cfg):
    from symjax.train.loop import stage_masks

    assert stage_masks(debug_cfg, 2)[1].tolist() == [1.0] * 7  # the paper's Eq. 4
    cfg = dataclasses.replace(
        debug_cfg, train=dataclasses.replace(debug_cfg.train, stage2_force_weight=0.25)
    )
    assert stage_masks(cfg, 2)[1].tolist() == [1.0] * 3 + [0.25] * 4
    assert stage_masks(cfg, 1)[1].tolist() == [0.0] * 3 + [1.0] * 4  # stage 1 keeps its own


def _cfg(debug_cfg, epochs=4):
    return dataclasses.replace(
        debug_cfg,
        train=dataclasses.replace(
            debug_cfg.train, epochs=epochs, stage1_epochs=2, checkpoint_every=1, seeds=(0,)
        ),
    )


def test_resume_ends_where_an_uninterrupted_run_ends(ds_dir, debug_cfg, tmp_path):
    cfg, ds = _cfg(debug_cfg), load_dataset(ds_dir)
    full = train_variant(cfg, ds, "ours", tmp_path / "full", progress=False)
    train_variant(cfg, ds, "ours", tmp_path / "cut", progress=False, stop_after=3)  # interrupted
    resumed = train_variant(cfg, ds, "ours", tmp_path / "cut", progress=False)
    a = [np.asarray(x) for x in __import__("jax").tree.leaves(full.params)]
    b = [np.asarray(x) for x in __import__("jax").tree.leaves(resumed.params)]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)
    lines = [json.loads(s) for s in (tmp_path / "cut" / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in lines] == [1, 2, 3, 4]
    assert (tmp_path / "full" / "ckpt" / "best").exists() and (
        tmp_path / "full" / "norm.json"
    ).exists()


def test_checkpoint_round_trip_predicts_the_same(ds_dir, debug_cfg, tmp_path):
    cfg, ds = _cfg(debug_cfg, epochs=2), load_dataset(ds_dir)
    first = train_variant(cfg, ds, "ours", tmp_path / "r", progress=False)
    again = train_variant(cfg, ds, "ours", tmp_path / "r", progress=False)  # nothing left: loads
    d, a = ds.arrays["depth"][:4], ds.arrays["actions"][:4]
    np.testing.assert_allclose(first.predict(d, a)[0], again.predict(d, a)[0], rtol=1e-5, atol=1e-6)


def test_nan_loss_stops_with_the_step_named(ds_dir, debug_cfg, tmp_path):
    cfg = _cfg(debug_cfg)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, lr=float("nan")))
    with pytest.raises(TrainingError, match=r"NaN/inf loss at epoch \d+, step \d+"):
        train_variant(cfg, load_dataset(ds_dir), "ours", tmp_path / "nan", progress=False)


def test_nan_weights_after_the_last_step_stop_on_the_validation_loss(ds_dir, debug_cfg, tmp_path):
    """One step per epoch and a NaN learning rate: the step's loss (taken before the update) is
    finite, the weights after it are not. The validation loss stops the run, before epoch 1 is
    logged or checkpointed."""
    cfg = _cfg(debug_cfg)
    cfg = dataclasses.replace(
        cfg, train=dataclasses.replace(cfg.train, lr=float("nan"), batch_size=1000)
    )
    msg = (
        r"^ours: NaN/inf validation loss \(val_loss\) at epoch 1, seed 0; no checkpoint was written"
    )
    with pytest.raises(TrainingError, match=msg):
        train_variant(cfg, load_dataset(ds_dir), "ours", tmp_path / "nan", progress=False)
    assert not (tmp_path / "nan" / "ckpt" / "last" / "1").exists()
    assert (tmp_path / "nan" / "metrics.jsonl").read_text() == ""


def test_table1_end_to_end_on_debug(ds_dir, debug_cfg, tmp_path):
    from symjax.stages.table1 import main

    res = main(debug_cfg, ds_dir, tmp_path / "t1", progress=False)
    assert set(res["effect_error_cm"]) == {"ours", "single_stage", "fully_connected"}
    for r in res["effect_error_cm"].values():
        assert len(r["runs"]) == 2 and all(0 < x < 100 for x in r["runs"])
    assert set(res["effect_error_pvalues"]) == {"single_stage", "fully_connected"}
    assert all(0 <= p <= 1 for p in res["effect_error_pvalues"].values())
    s = res["symbols"]["ours"]
    assert 1 <= s["distinct_z_o"] <= 8 and 1 <= s["distinct_z_a"] <= 32
    assert set(s["object_x_z_o"]) == {"cube", "block_x"}
    assert (tmp_path / "t1" / "figures" / "learned_effects_cube_2d.png").stat().st_size > 1000
    assert json.loads((tmp_path / "t1" / "results.json").read_text())["preset"] == "debug"
    for seeds in res["per_seed"].values():  # every seed's layout floor, fitted on its train rows
        for d in seeds:
            assert 0 < d["layout_floor_cm"] < 100 and 0 <= d["layout_unseen_cells"] <= 1
            assert set(d["layout_floor_by_object_cm"]) == {"cube", "block_x"}
            assert 0 < d["direction_floor_cm"] < 100
            assert all(0 <= r <= 1 + 1e-9 for r in d["direction_resultant"].values())
            assert all(-1e-9 <= r <= 1 + 1e-9 for r in d["start_r2"].values())
            for g in d["shared_object_symbols"]:  # only objects this seed gives one symbol
                a, b = g["objects"]
                assert d["object_symbols"][a] == d["object_symbols"][b] == g["z_o"]
    # a later single-variant run (e.g. one GPU call per variant) keeps the others in the table
    again = main(debug_cfg, ds_dir, tmp_path / "t1", variants=["single_stage"], progress=False)
    assert again["effect_error_cm"] == res["effect_error_cm"]
    assert again["effect_error_pvalues"] == res["effect_error_pvalues"]


def test_train_refuses_a_corrupt_dataset(ds_dir, tmp_path, capsys):
    import shutil

    from symjax.cli import main

    bad = tmp_path / "bad"
    shutil.copytree(ds_dir, bad)
    m = json.loads((bad / "manifest.json").read_text())
    m["schema_version"] = 99
    (bad / "manifest.json").write_text(json.dumps(m))
    assert (
        main(["train", "--preset", "debug", "--data", str(bad), "--out", str(tmp_path / "o")]) == 2
    )
    assert "schema_version" in capsys.readouterr().err


def test_code_usage_and_stage1_collapse_are_read_from_the_symbols():
    from symjax.train.evaluate import codes_in_use, stage1_codes

    prim = np.repeat([0, 1, 2], 100)
    # stage-1 codes (first 2 of 5 bits) 0, 1, 2 for the three primitives; 3 directions each
    za = np.concatenate([np.arange(100) % 3 + 8 * p for p in range(3)])
    assert codes_in_use(za, prim, 32) == {"push": 3, "pick_place_x": 3, "pick_place_y": 3}
    ok = stage1_codes(za, prim, 5, 2)
    assert not ok["collapsed"] and ok["codes"]["push"] == [100, 0, 0, 0]
    # pick-X and pick-Y on one stage-1 code: collapsed
    merged = np.where(prim == 2, za - 8, za)
    assert stage1_codes(merged, prim, 5, 2)["collapsed"]
    # one stage-1 bit never set: collapsed too
    dead = za & 0b10111
    assert stage1_codes(dead, prim, 5, 2)["collapsed"]
    # a code below 2 % of a primitive's rows is not in use
    rare = za.copy()
    rare[0] = 31
    assert codes_in_use(rare, prim, 32)["push"] == 3


def test_direction_resultant_tells_sharp_codes_from_mixed_ones():
    from symjax.train.evaluate import direction_resultant

    prim = np.zeros(8, int)  # pushes: two codes, each of one direction
    params = np.zeros((8, 2))
    params[4:, 0] = np.pi / 2
    sharp = direction_resultant(np.repeat([0, 1], 4), prim, params)
    assert sharp == {"push": pytest.approx(1.0)}
    # one code holding two opposite directions half and half: no direction at all
    mixed = direction_resultant(
        np.zeros(8, int), prim, np.where(np.arange(8)[:, None] < 4, 0.0, np.pi) * [1, 0]
    )
    assert mixed["push"] == pytest.approx(0.0, abs=1e-9)


def test_start_r2_is_the_share_of_start_variance_the_codes_hold():
    from symjax.train.evaluate import start_r2

    start = np.array([[0.5, 0.0, 0], [0.5, 0.1, 0], [0.8, 0.0, 0], [0.8, 0.1, 0]])
    prim = np.zeros(4, int)
    # codes by x: x's variance (0.09) of the total (0.09 + 0.01) is explained
    assert start_r2(np.array([0, 0, 1, 1]), prim, start)["push"] == pytest.approx(0.9)
    assert start_r2(np.array([0, 1, 0, 1]), prim, start)["push"] == pytest.approx(0.1)
    assert start_r2(np.zeros(4, int), prim, start)["push"] == pytest.approx(0.0)


def test_layout_floor_is_the_error_of_the_cell_means():
    """Two cells whose effects are constant per cell: the floor is 0 on rows of those cells; a
    row of a cell no fitting row holds gets the mean of all fitting rows."""
    from symjax.train.evaluate import layout_floor_cm

    T = 4
    a, b = np.full((T, 3), 0.01), np.full((T, 3), -0.01)
    fit_cells = np.array([3, 3, 7, 7, 7])
    fit = np.stack([a, a, b, b, b])
    floor, unseen = layout_floor_cm(fit_cells, fit, np.array([7, 3]), np.stack([b, a]))
    assert floor == pytest.approx([0.0, 0.0]) and unseen == 0.0
    # cell 5 is unseen: predicted by the mean of all fitting rows (-0.002 per axis)
    floor, unseen = layout_floor_cm(fit_cells, fit, np.array([5, 3]), np.stack([a, a]))
    assert floor == pytest.approx([100 * 3 * 0.012, 0.0]) and unseen == 0.5
    # noise within a cell: the mean's error is the noise's mean absolute deviation
    noisy = np.stack([a + 0.002, a - 0.002])
    floor, _ = layout_floor_cm(np.array([3, 3]), noisy, np.array([3]), noisy[:1])
    assert floor == pytest.approx([100 * 3 * 0.002])


def test_shared_symbol_gap_tells_one_behaviour_from_two():
    """Three objects under the same actions: b behaves as a (their effects differ by noise
    only), c moves twice as far; sharing a symbol, a-b has a gap near the noise, a-c far above."""
    from types import SimpleNamespace

    from symjax.train.evaluate import shared_symbol_gaps

    rng = np.random.default_rng(0)
    per, T = 40, 5  # rows per object; one push direction per row, 8 sectors
    direction = np.tile(np.arange(8) * np.pi / 4, per // 8)
    move = np.stack([np.cos(direction), np.sin(direction), 0 * direction], -1)  # [per, 3]
    effects, objects = [], []
    for j, scale in enumerate((0.05, 0.05, 0.10)):
        ramp = np.linspace(0, 1, T)[None, :, None]
        effects.append(scale * move[:, None] * ramp + rng.normal(0, 0.005, (per, T, 3)))
        objects.append(np.full(per, j))
    n = 3 * per
    arrays = {"effects": np.concatenate(effects), "object": np.concatenate(objects),
              "primitive": np.zeros(n, int),
              "params": np.stack([np.tile(direction, 3), np.full(n, 0.1)], 1)}  # fmt: skip
    ds = SimpleNamespace(arrays=arrays, objects=["a", "b", "c"], n=n)
    out = shared_symbol_gaps({"a": 0, "b": 0, "c": 0}, ds, np.arange(n))
    gaps = {tuple(g["objects"]): g for g in out}
    assert set(gaps) == {("a", "b"), ("a", "c"), ("b", "c")}
    assert all(g["cells"] == 8 for g in out)
    ab, ac = gaps[("a", "b")], gaps[("a", "c")]
    assert ab["gap_cm"] < 2 * ab["noise_cm"]  # one behaviour: a gap of the noise's size
    assert ac["gap_cm"] > 3 * ac["noise_cm"]  # 5 cm further at the end: well above it
    assert shared_symbol_gaps({"a": 0, "b": 1, "c": 2}, ds, np.arange(n)) == []


def test_code_usage_entropy_is_one_for_even_codes_and_zero_for_one_code():
    import jax.numpy as jnp

    from symjax.train.losses import code_usage_entropy

    codes = np.array([[b >> 1 & 1, b & 1] for b in range(4)], np.float32)
    even = jnp.asarray(np.where(codes > 0, 20.0, -20.0))  # four samples, one per code
    np.testing.assert_allclose(float(code_usage_entropy(even)), 1.0, atol=1e-5)
    one = jnp.full((4, 2), 20.0)
    np.testing.assert_allclose(float(code_usage_entropy(one)), 0.0, atol=1e-5)
    # a masked bit is not counted: two codes used evenly on the one bit kept
    half = float(code_usage_entropy(even, jnp.array([1.0, 0.0])))
    np.testing.assert_allclose(half, 1.0, atol=1e-5)


def test_early_stopping_ends_when_no_seed_improves_and_stays_ended(ds_dir, debug_cfg, tmp_path):
    base = _cfg(debug_cfg, epochs=10)
    # lr 0: the validation loss never improves after the first stage-2 epoch
    cfg = dataclasses.replace(base, train=dataclasses.replace(base.train, lr=0.0, patience=2))
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, checkpoint_every=5))
    ds = load_dataset(ds_dir)
    train_variant(cfg, ds, "ours", tmp_path / "es", progress=False)
    path = tmp_path / "es" / "metrics.jsonl"
    epochs = [json.loads(s)["epoch"] for s in path.read_text().splitlines()]
    assert epochs == [1, 2, 3, 4, 5]  # 2 of stage 1, the best, then 2 without improvement
    train_variant(cfg, ds, "ours", tmp_path / "es", progress=False)  # resumed: already done
    assert [json.loads(s)["epoch"] for s in path.read_text().splitlines()] == epochs


def test_a_resume_keeps_each_epoch_once_in_the_metrics(ds_dir, debug_cfg, tmp_path):
    cfg = _cfg(debug_cfg, epochs=4)
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, checkpoint_every=2))
    ds = load_dataset(ds_dir)
    train_variant(cfg, ds, "ours", tmp_path / "m", progress=False, stop_after=3)
    path = tmp_path / "m" / "metrics.jsonl"
    # a crash after epoch 4 was logged but before its checkpoint was written
    with path.open("a") as f:
        f.write(json.dumps({"epoch": 4, "stage": 2, "train_loss": [0.0], "val_loss": [0.0]}) + "\n")
    train_variant(cfg, ds, "ours", tmp_path / "m", progress=False)
    assert [json.loads(s)["epoch"] for s in path.read_text().splitlines()] == [1, 2, 3, 4]


@pytest.mark.slow  # ~45 s: trains two seeds
def test_a_run_resumes_only_with_its_seeds_and_a_load_writes_nothing(ds_dir, debug_cfg, tmp_path):
    cfg, ds = _cfg(debug_cfg, epochs=2), load_dataset(ds_dir)
    out = tmp_path / "ours"
    train_variant(cfg, ds, "ours", out, seeds=(0, 1), progress=False)
    files = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    train_variant(cfg, ds, "ours", out, seeds=(0, 1), progress=False, load_only=True)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == files  # an input stays as it was
    told = r"started with seeds \(0, 1\), this call asks for seeds \(0,\): resume it with its seeds"
    with pytest.raises(TrainingError, match=told + r" \(--train.seeds 0 1\)"):
        train_variant(cfg, ds, "ours", out, seeds=(0,), progress=False)
    (out / "seeds.json").unlink()  # a run begun before the seeds were recorded
    with pytest.raises(TrainingError, match=r"started with 2 seeds, this call asks for seeds"):
        train_variant(cfg, ds, "ours", out, seeds=(0, 1, 2), progress=False)
