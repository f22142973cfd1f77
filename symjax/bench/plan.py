"""`symjax bench plan`: A* latency over the preset's Task 1 / Task 2 tests on an agent's library,
against the same search calling the decoder at every node."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from symjax.config import Config
from symjax.library import EffectLibrary


def resolve_agent(
    cfg: Config, agent: str | Path | None, data: str | Path | None, progress: bool
) -> Path:
    """The agent folder: `agent` itself or agent/agent (a run's plan/ folder). When neither holds
    one, the preset's agent is trained into `agent` (default runs/<preset>/plan) from `data`
    (default data/<preset>, collected first if absent)."""
    run = Path(agent) if agent else Path("runs") / cfg.preset / "plan"
    for d in (run, run / "agent"):
        if (d / "agent.json").exists():
            return d
    from symjax.act.agent import train_agent

    data = Path(data) if data else Path("data") / cfg.preset
    if not (data / "manifest.json").exists():
        from symjax.data.collect import collect

        collect(cfg, data, progress=progress)
    train_agent(cfg, data, run, progress=progress)
    return run / "agent"


def _timed(fn, *args):
    """(fn(*args), wall ms, process CPU ms): CPU time is what the plan costs when other
    processes share the cores; wall time is its latency."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = fn(*args)
    return res, 1000 * (time.perf_counter() - t0), 1000 * (time.process_time() - c0)


def _stats(wall: list[float], cpu: list[float], results: list) -> dict:
    reached = [r.reached for r in results]
    out = {
        "median_ms": float(np.median(wall)),
        "p95_ms": float(np.percentile(wall, 95)),
        "max_ms": float(np.max(wall)),
        "cpu_median_ms": float(np.median(cpu)),
        "cpu_p95_ms": float(np.percentile(cpu, 95)),
        "expansions_median": float(np.median([r.expansions for r in results])),
        "reached_pct": 100.0 * float(np.mean(reached)),
        "budget_spent_pct": 100.0 * float(np.mean(["budget" in r.message for r in results])),
        "plans": len(wall),
    }
    if any(reached):
        out["reached_median_ms"] = float(
            np.median([w for w, r in zip(wall, reached, strict=True) if r])
        )
    return out


def plan_cases(cfg: Config, z_o_of: dict[str, list[int]]) -> list[tuple]:
    """(task, object, z_o, start [3], goal [3]) of run 0's tests of every task object."""
    from symjax.act.tasks import make_tests
    from symjax.sim.scene import build_scene

    cases = []
    for obj, z_os in z_o_of.items():
        scene = build_scene(obj)
        for task in (1, 2):
            tests = make_tests(cfg, task, cfg.plan.tests_per_object, 0, scene)
            for z_o in z_os:
                for s, g in zip(tests.start, tests.goal, strict=True):
                    cases.append((task, obj, z_o, np.array([s[0], s[1], scene.rest_z]), g))
    return cases


def time_planners(
    cfg: Config, library: EffectLibrary, cases: list[tuple], decoder=None, naive_tests: int = 30
) -> dict:
    """Library A* (`execute.safe_plan`, as execution plans: the compiled search) on every case,
    and the numpy search on the same cases (the engines' agreement); the decoder-in-the-loop A*
    (`bench.naive_planner`, `decoder` a DecoderEffects: the plain search's loop with the decoder
    called at every expanded node) on `naive_tests` cases spread over them, against both library
    engines on the same cases."""
    from symjax.act.execute import safe_plan
    from symjax.bench.naive_planner import naive_plan
    from symjax.planning.astar import PlanParams, resolve_engine

    params = PlanParams.from_config(cfg.plan)
    compiled = resolve_engine("auto") == "numba"

    def library_plan(z_o, start, goal, engine="auto"):
        E, allowed = library.for_object(z_o), library.allowed(z_o)
        return safe_plan(E, allowed, start, goal, params, engine=engine)

    def numpy_plan(z_o, start, goal):
        return library_plan(z_o, start, goal, "numpy")

    library_plan(*cases[0][2:])  # warm-up (and the kernel's compile)
    runs = [_timed(library_plan, *c[2:]) for c in cases]
    results, wall, cpu = (list(x) for x in zip(*runs, strict=True))
    out = _stats(wall, cpu, results)
    out["engine"] = "compiled (numba)" if compiled else "numpy (numba not installed)"
    out["per_task"] = {}
    for task in (1, 2):
        idx = [i for i, c in enumerate(cases) if c[0] == task]
        out["per_task"][f"task{task}"] = _stats(
            [wall[i] for i in idx], [cpu[i] for i in idx], [results[i] for i in idx]
        )
    if compiled:
        runs = [_timed(numpy_plan, *c[2:]) for c in cases]
        ref, n_wall, n_cpu = (list(x) for x in zip(*runs, strict=True))
        out["numpy_engine"] = _stats(n_wall, n_cpu, ref) | _agreement(results, ref)
    if decoder is None:
        return out
    pick = np.unique(
        np.linspace(0, len(cases) - 1, min(naive_tests, len(cases))).round().astype(int)
    )
    # the library plans of these tests first, five times each (their median: a plan of 0.4 ms
    # feels the machine's jitter), then the naive ones: a library plan timed right after a naive
    # one pays for the decoder's threads, which XLA keeps spinning for a while after each call
    lib, lib_np, refs = [], [], []
    for i in pick:
        _, _, z_o, start, goal = cases[i]
        lib.append(np.median([_timed(library_plan, z_o, start, goal)[1:] for _ in range(5)], 0))
        runs = [_timed(numpy_plan, z_o, start, goal) for _ in range(3)]
        lib_np.append(np.median([r[1:] for r in runs], axis=0))
        refs.append(runs[0][0])
    z_o = cases[0][2]
    _, compile_ms, _ = _timed(decoder, z_o, np.flatnonzero(library.allowed(z_o)))
    naive, calls, same = [], [], 0
    for i, ref in zip(pick, refs, strict=True):
        _, _, z_o, start, goal = cases[i]
        before = decoder.calls
        res, *t = _timed(naive_plan, decoder, z_o, library.allowed(z_o), start, goal, params)
        calls.append(decoder.calls - before)
        naive.append(t)
        # the same moves as the same (numpy) search over the library: steps add up in any
        # order, and decoder round-off (~1e-9 m) may reorder steps of equal cost
        same += sorted(res.steps) == sorted(ref.steps) and res.reached == ref.reached
    (n_wall, n_cpu), (l_wall, l_cpu) = np.median(naive, axis=0), np.median(lib, axis=0)
    np_wall, np_cpu = np.median(lib_np, axis=0)
    out |= {
        "naive_median_ms": float(n_wall),
        "naive_p95_ms": float(np.percentile(np.asarray(naive)[:, 0], 95)),
        "naive_cpu_median_ms": float(n_cpu),
        "naive_plans": len(pick),
        "naive_same_plans": int(same),
        "naive_decoder_calls_median": float(np.median(calls)),
        "naive_compile_s": compile_ms / 1000,
        "library_median_ms_same_tests": float(l_wall),
        "library_cpu_median_ms_same_tests": float(l_cpu),
        "library_numpy_median_ms_same_tests": float(np_wall),
        "library_numpy_cpu_median_ms_same_tests": float(np_cpu),
        "speedup": float(n_wall / l_wall),
        "speedup_cpu": float(n_cpu / l_cpu),
        "speedup_same_search": float(n_wall / np_wall),
        "speedup_of_means": float(np.mean(naive, axis=0)[0] / np.mean(lib, axis=0)[0]),
        "naive_ms_per_test": [float(t[0]) for t in naive],
        "library_ms_per_test": [float(t[0]) for t in lib],
    }
    return out


def _agreement(results: list, ref: list) -> dict:
    """How the compiled search's plans compare with the numpy search's on the same tests."""
    both = [(a, b) for a, b in zip(results, ref, strict=True) if a.reached and b.reached]
    diff = np.array([abs(a.cost - b.cost) for a, b in both] or [0.0])
    missed = [(a, b) for a, b in zip(results, ref, strict=True) if not a.reached and not b.reached]
    return {
        "same_reached_pct": 100.0
        * float(np.mean([a.reached == b.reached for a, b in zip(results, ref, strict=True)])),
        "same_cost_pct": 100.0 * float(np.mean(diff <= 1e-6)),
        "max_cost_diff_m": float(diff.max()),
        "unreached_distance_diff_mean_m": float(
            np.mean([a.distance - b.distance for a, b in missed]) if missed else 0.0
        ),
    }


def bench_plan(
    cfg: Config,
    agent: str | Path | None = None,
    data: str | Path | None = None,
    naive_tests: int = 30,
    progress: bool = False,
    agent_timing: bool = True,
) -> dict:
    """Planner latency on the agent's library over the tests of `cfg` (its task objects,
    tests_per_object, run 0). Object symbols come from the agent's effect network; without it
    every object symbol with support is planned for, and the naive planner is not run.
    agent_timing: also the agent's load and `symjax plan` times (`bench.agent.bench_agent`)."""
    from symjax.act.agent import load_agent
    from symjax.act.run_tasks import object_symbol
    from symjax.bench.agent import bench_agent
    from symjax.bench.naive_planner import DecoderEffects

    agent_dir = resolve_agent(cfg, agent, data, progress)
    loaded = load_agent(agent_dir)
    trained, library, why = loaded.trained, loaded.library, ""
    m, norm, s = trained.model(0), trained.norm, trained.cfg.model
    decoder, library, redecoded = _checked(
        DecoderEffects(m, norm.effect_mean, norm.effect_std, s.s_o, s.s_a), library
    )
    if decoder is None:
        why = "the agent's effect network does not decode to its library"
    if decoder is not None:
        z_o_of = {obj: [object_symbol(trained, obj, cfg)] for obj in cfg.plan.task_objects}
    else:
        support = [z for z in range(library.E.shape[0]) if library.seen(z)]
        z_o_of = {obj: support for obj in cfg.plan.task_objects}
    out = time_planners(cfg, library, plan_cases(cfg, z_o_of), decoder, naive_tests)
    out |= {
        "agent": str(agent_dir),
        "preset": cfg.preset,
        "tests_per_object": cfg.plan.tests_per_object,
        "max_expansions": cfg.plan.max_expansions,
        "z_o": z_o_of,
    }
    if decoder is None:
        out["naive"] = why
    if redecoded is not None:
        out["library_redecoded_max_diff_m"] = redecoded
    if agent_timing:
        out["agent_timing"] = bench_agent(agent_dir, cfg.collect.backend)
    return out


_SAME_NETWORK_M = 1e-3  # decoded here vs the library: a device's matmul precision, not a network


def _checked(decoder, library: EffectLibrary):
    """(decoder, library, None) if the decoder reproduces the library's effects (to float32
    round-off); (decoder, the library decoded here with the same support, the largest
    difference in m) if it differs by less than _SAME_NETWORK_M, as a library built on a GPU
    (TF32 matmuls) does on a CPU, so that the naive planner and the library agree;
    else (None, library, None)."""
    n_a = library.E.shape[1]
    here = np.stack([decoder(z_o, np.arange(n_a)) for z_o in range(library.E.shape[0])])
    decoder.calls = 0
    if np.allclose(here, library.E, atol=1e-5, rtol=1e-4):
        return decoder, library, None
    diff = float(np.abs(here - library.E).max())
    if diff < _SAME_NETWORK_M:
        return decoder, EffectLibrary(here, library.support, library.threshold), diff
    return None, library, None
