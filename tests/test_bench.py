"""`symjax bench` collect / train / plan: schema and finite positive numbers; naive A* = library
A*."""

import dataclasses
import json
import math

import numpy as np
import pytest


def positive_finite(d: dict, keys) -> None:
    for k in keys:
        assert isinstance(d[k], float) and math.isfinite(d[k]) and d[k] > 0, (k, d[k])


@pytest.fixture(scope="module")
def decoder_and_library(debug_cfg):
    """A debug effect network with random weights (effects of a few cm) as a
    DecoderEffects, and the library `symjax.library` builds from the same network."""
    from flax import nnx

    from symjax.bench.naive_planner import DecoderEffects
    from symjax.bench.train import random_init
    from symjax.library import EffectLibrary, decode_all
    from symjax.train.loop import build_model

    m = debug_cfg.model
    model = nnx.merge(*random_init(lambda key: build_model(debug_cfg, "ours", key)))
    mean, std = np.zeros(7, np.float32), np.full(7, 0.05, np.float32)
    E = np.asarray(decode_all(model, m.s_o, m.s_a)) * std + mean
    support = np.full((2**m.s_o, 2**m.s_a), 5)
    library = EffectLibrary(E[..., :3].astype(np.float32), support, 3)
    return DecoderEffects(model, mean, std, m.s_o, m.s_a), library


@pytest.mark.slow  # ~16 s: a benchmark run
def test_train_schema(debug_cfg):
    from symjax.bench.train import bench_train

    r = bench_train(debug_cfg, effect_steps=1, cnmp_steps=1, reps=1, batch=4, seeds=2, cnmp_batch=4)
    positive_finite(r, ["effect_samples_per_s", "cnmp_samples_per_s", "effect_steps_per_s"])
    assert r["effect"]["models"] == 2 and r["effect"]["batch"] == 4
    assert r["effect_samples_per_s"] == pytest.approx(2 * r["effect_samples_per_s_per_model"])


def test_naive_equals_library_planner(debug_cfg, decoder_and_library):
    """Same (plain) search: with effects bit-identical to the library's (the library taken from
    the same jitted call) every field of the result agrees; the decoder runs once per expanded
    node plus once at the root. Against the library built by `decode_all`, the plans agree."""
    from symjax.bench.naive_planner import naive_plan
    from symjax.planning import PlanParams, plan

    decoder, library = decoder_and_library
    params = dataclasses.replace(PlanParams.from_config(debug_cfg.plan), max_expansions=200)
    rng = np.random.default_rng(0)
    start = np.array([0.65, 0.0, 0.025])
    n_reached = 0
    for z_o in range(2):
        all_a = np.ones(library.E.shape[1], bool)
        exact = decoder(z_o, np.flatnonzero(all_a))
        for _ in range(3):
            a, t = rng.integers(library.E.shape[1], size=2), rng.integers(library.T, size=2)
            goal = start + exact[a[0], t[0]] + exact[a[1], t[1]]
            calls = decoder.calls
            naive = naive_plan(decoder, z_o, all_a, start, goal, params)
            ref = plan(exact, all_a, start, goal, params, engine="numpy")
            assert naive.steps == ref.steps and naive.expansions == ref.expansions
            assert naive.cost == ref.cost and naive.message == ref.message
            np.testing.assert_array_equal(naive.positions, ref.positions)
            if ref.reached:
                n_reached += 1
                assert decoder.calls - calls == ref.expansions + 1
            allowed = library.allowed(z_o) & (rng.random(len(all_a)) < 0.7)
            allowed[a[0]] = True
            built = plan(library.for_object(z_o), allowed, start, goal, params, engine="numpy")
            assert naive_plan(decoder, z_o, allowed, start, goal, params).steps == built.steps
    assert n_reached >= 3


def test_plan_schema(debug_cfg, decoder_and_library):
    from symjax.bench.plan import plan_cases, time_planners

    decoder, library = decoder_and_library
    cases = plan_cases(debug_cfg, {"cube": [0, 1]})
    assert len(cases) == 2 * 2 * debug_cfg.plan.tests_per_object
    r = time_planners(debug_cfg, library, cases, decoder, naive_tests=2)
    positive_finite(
        r, ["median_ms", "p95_ms", "cpu_median_ms", "naive_median_ms", "speedup", "speedup_cpu"]
    )
    assert r["p95_ms"] >= r["median_ms"] and r["plans"] == len(cases)
    assert r["naive_plans"] == 2 and r["naive_same_plans"] == 2
    assert set(r["per_task"]) == {"task1", "task2"}
    assert r["engine"].startswith("compiled")
    q = r["numpy_engine"]  # the two library engines on the same tests
    assert q["plans"] == len(cases) and q["same_reached_pct"] == 100.0
    assert q["same_cost_pct"] == 100.0 and q["max_cost_diff_m"] == 0.0  # node for node
    positive_finite(r, ["library_numpy_median_ms_same_tests", "speedup_same_search"])
    assert r["speedup"] == pytest.approx(r["naive_median_ms"] / r["library_median_ms_same_tests"])


def test_markdown_and_timing(tmp_path):
    from symjax.bench.report import read_timing, to_markdown

    path = tmp_path / "results.json"
    path.write_text(json.dumps({"timing_s": {"collect": 40, "train": 300.5, "total": 400}}))
    timing = read_timing(path)
    assert timing == {"collect": 40.0, "train": 300.5, "total": 400.0}
    md = to_markdown({"machine": "m", "timing_s": timing, "timing_source": str(path)})
    assert "| train | 300.5 |" in md
    path.write_text("{}")
    with pytest.raises(ValueError, match="timing_s"):
        read_timing(path)


@pytest.mark.slow
def test_cli_bench_plan_trains_a_debug_agent(tmp_path, monkeypatch):
    """`symjax bench plan` without an agent trains the debug one, runs the naive planner on the
    restored network and merges into an existing machine JSON, keeping its other sections."""
    from symjax.cli import main

    out = tmp_path / "bench"
    out.mkdir()
    row = {"batch": 16, "steps_per_s": 1.0, "interactions_per_s": 1.0, "compile_s": 0.0}
    collect = {"cpu": {"steps_per_s": 1.0, "interactions_per_s": 1.0, "batch": 16, "sweep": [row]}}
    (out / "test.json").write_text(json.dumps({"machine": "test", "collect": collect}))
    monkeypatch.chdir(tmp_path)
    argv = ["bench", "plan", "--preset", "debug", "--machine", "test", "--out", str(out)]
    argv += ["--agent", str(tmp_path / "run"), "--data", str(tmp_path / "data"), "--quiet"]
    assert main(argv + ["--naive-tests", "2"]) == 0
    res = json.loads((out / "test.json").read_text())
    assert res["collect"] == collect and res["machine"] == "test"
    positive_finite(res["plan"], ["median_ms", "p95_ms", "naive_median_ms", "speedup"])
    assert res["plan"]["naive_same_plans"] == res["plan"]["naive_plans"] == 2
    assert (tmp_path / "run" / "agent" / "library.npz").exists()
    assert "### planning on test" in (out / "test.md").read_text()


@pytest.mark.slow
def test_mjx_profile_variant_changes_only_its_copy():
    """experiments.mjx_profile: a variant's physics setting takes effect (without constraints the
    object falls through the table) and the cached scene every other caller shares is untouched."""
    import mujoco

    from experiments.mjx_profile import VARIANTS, measure
    from symjax.sim.scene import build_scene

    name = "no constraints: no contacts, no solver (upper bound)"
    flags = build_scene("cube").m.opt.disableflags
    row, _ = measure(name, VARIANTS[name], batch=2, points=2, preset="debug")
    from symjax.config import get_config

    assert row["steps"] == 2 * 2 * get_config("debug").sim.n_sub and row["steps_per_s"] > 0
    assert row["object_z_mean"] < 0.0  # fell through the table top (z ~ 0.025 when resting)
    assert build_scene("cube").m.opt.disableflags == flags
    assert not flags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT


def test_collect_schema(debug_cfg):
    """The cpu backend over a two-point sweep: one row per batch, the best row on top, and steps/s
    that are the batch's physics steps over its measured seconds."""
    from symjax.bench.collect import bench_collect

    res = bench_collect(debug_cfg, [2, 4], ["cpu"])["cpu"]
    assert [r["batch"] for r in res["sweep"]] == [2, 4]
    steps = debug_cfg.sim.T * debug_cfg.sim.n_sub
    for r in res["sweep"]:
        positive_finite(r, ["seconds", "steps_per_s", "interactions_per_s"])
        assert r["compile_s"] == 0.0
        assert math.isclose(r["steps_per_s"], r["batch"] * steps / r["seconds"])
    best = max(res["sweep"], key=lambda r: r["interactions_per_s"])
    assert (res["batch"], res["steps_per_s"]) == (best["batch"], best["steps_per_s"])


def test_library_decoded_again_when_another_device_built_it(decoder_and_library):
    """A library off by a device's matmul precision (0.1 mm) is decoded again here, keeping its
    support; one off by a centimetre belongs to another network: no naive planner."""
    from symjax.bench.plan import _checked
    from symjax.library import EffectLibrary

    decoder, library = decoder_and_library
    same = _checked(decoder, library)
    assert same[0] is decoder and same[1] is library and same[2] is None
    near = EffectLibrary(library.E + np.float32(1e-4), library.support, library.threshold)
    dec, redone, diff = _checked(decoder, near)
    assert dec is decoder and diff == pytest.approx(1e-4, rel=0.05)
    np.testing.assert_allclose(redone.E, library.E, atol=1e-6)
    np.testing.assert_array_equal(redone.support, library.support)
    far = EffectLibrary(library.E + np.float32(0.01), library.support, library.threshold)
    assert _checked(decoder, far)[0] is None


@pytest.mark.slow  # ~14 s: a benchmark in a fresh interpreter
def test_agent_timing_in_a_fresh_interpreter(tmp_path, debug_cfg, monkeypatch):
    """bench_agent: load and plan times of an agent folder, measured in a fresh interpreter; the
    second load and the warm plan are the repeated calls; the markdown states them."""
    import dataclasses

    from agent_folder import random_agent

    from symjax.bench.agent import bench_agent
    from symjax.bench.report import _agent_md

    cfg = dataclasses.replace(
        debug_cfg, collect=dataclasses.replace(debug_cfg.collect, backend="cpu")
    )
    path = random_agent(cfg, tmp_path / "agent")
    monkeypatch.setenv("SYMJAX_XLA_CACHE", "off")  # nothing of this test's compiles kept on disk
    r = bench_agent(path, "cpu", cli=False)
    positive_finite(r, ["imports_s", "load_s", "load_again_s", "plan_first_s", "plan_warm_s"])
    assert r["xla_cache"] is None and "cli_plan_s" not in r
    assert r["test"] == {"task": 1, "object": "cube", "seed": 0, "backend": "cpu"}
    assert 1 <= r["steps"] <= cfg.plan.d_max and 0 <= r["replans"] < cfg.plan.d_max
    md = _agent_md(r | {"cli_plan_s": 9.5}, str(path))
    assert f"load {r['load_s']:.2f} s" in md and "One `symjax plan` call, start to end: 9.5 s" in md
