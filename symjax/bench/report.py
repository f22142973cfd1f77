"""`symjax bench` driver: measure sections, merge them into <machine>.json, write <machine>.md."""

from __future__ import annotations

import dataclasses
import json
import os
import platform
from pathlib import Path

from symjax.bench.collect import bench_collect, bench_dataset, machine_name
from symjax.config import Config
from symjax.io import read_json, write_json

SECTIONS = ("collect", "train", "plan", "eval", "stages", "all")
EVAL_AGENT = "results/quick/plan/agent"  # the shipped agent: what `bench eval` times by default
STAGES = ("collect", "train", "cnmp", "plan", "execute", "total")


def _collect_md(res: dict) -> list[str]:
    lines = [
        f"### collect on {res['machine']}",
        "",
        "| backend | batch | physics steps/s | interactions/s | compile s |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for backend, r in res["collect"].items():
        for row in r["sweep"]:
            lines.append(
                f"| {backend} | {row['batch']} | {row['steps_per_s']:,.0f} | "
                f"{row['interactions_per_s']:,.1f} | {row['compile_s']:.1f} |"
            )
    if "dataset" in res:
        d = res["dataset"]
        lines += [
            "",
            f"`{d['preset']}` dataset: {d['rows']} interactions in {d['seconds']:.1f} s "
            f"({d['backend']} backend)",
        ]
    return lines


def _train_md(res: dict) -> list[str]:
    t = res["train"]
    lines = [
        f"### train steps on {res['machine']} (`{t['model_preset']}` networks, synthetic batches)",
        "",
        f"1-min load average at the start: {t.get('load_avg_1m', float('nan')):.1f} on "
        f"{res.get('cpus')} cores.",
        "",
        "| step | batch x models | epoch mode | steps/s | samples/s | per model | compile s |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    for name in ("effect", "cnmp"):
        r = t[name]
        lines.append(
            f"| {name} | {r['batch']} x {r['models']} | {r['epoch_mode']} | "
            f"{r['steps_per_s']:.2f} | {r['samples_per_s']:,.0f} | "
            f"{r['samples_per_s_per_model']:,.0f} | {r['compile_s']:.1f} |"
        )
    return lines


def _plan_md(res: dict) -> list[str]:
    p = res["plan"]
    lines = [
        f"### planning on {res['machine']} (`{p['preset']}` tests, library `{p['agent']}`)",
        "",
        f"Library A* (`safe_plan`, budget {p['max_expansions']} expansions), run 0's tests of "
        "every task object; wall time, and process CPU time (what the plan costs when other "
        "processes share the cores). 1-min load average at the start: "
        f"{p.get('load_avg_1m', float('nan')):.1f} on {res.get('cpus')} cores.",
        "",
        "| tests | plans | reached | budget spent | median ms | p95 ms | CPU median ms | "
        "CPU p95 ms | expansions median |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, r in [("all", p)] + list(p["per_task"].items()):
        lines.append(
            f"| {name} | {r['plans']} | {r['reached_pct']:.0f} % | {r['budget_spent_pct']:.0f} % | "
            f"{r['median_ms']:.1f} | {r['p95_ms']:.1f} | {r['cpu_median_ms']:.1f} | "
            f"{r['cpu_p95_ms']:.1f} | {r['expansions_median']:.0f} |"
        )
    if "reached_median_ms" in p:
        lines += ["", f"Plans that reach the goal: median {p['reached_median_ms']:.1f} ms."]
    if "library_redecoded_max_diff_m" in p:
        lines += [
            "",
            "The library was decoded again on this machine from the agent's network (it differed "
            f"by up to {1000 * p['library_redecoded_max_diff_m']:.3f} mm, another device's "
            "matmul precision), so that the naive planner plans over the same effects.",
        ]
    lines += ["", f"Search engine: {p.get('engine', 'numpy')}."]
    if "numpy_engine" in p:
        q = p["numpy_engine"]
        lines[-1] += (
            f" The numpy search on the same tests: median {q['median_ms']:.1f} ms, p95 "
            f"{q['p95_ms']:.1f} ms; the same outcome (reached or not) on "
            f"{q['same_reached_pct']:.0f} % of the tests, the same cost (to 1e-6 m) on "
            f"{q['same_cost_pct']:.0f} % of those both reach (largest difference "
            f"{1000 * q['max_cost_diff_m']:.2f} mm)."
        )
    if "naive_median_ms" in p:
        lines += [
            "",
            f"Decoder-in-the-loop A* (one jitted decoder call per expanded node) on "
            f"{p['naive_plans']} of these tests, against the library on the same tests (median "
            "of 5 plans each, timed just before): "
            f"median {p['naive_median_ms']:.1f} ms (CPU {p['naive_cpu_median_ms']:.1f} ms) against "
            f"{p['library_median_ms_same_tests']:.1f} ms (CPU "
            f"{p['library_cpu_median_ms_same_tests']:.1f} ms): the library is "
            f"**{p['speedup']:.1f}x** faster per plan ({p['speedup_cpu']:.1f}x in CPU time; "
            f"{p.get('speedup_of_means', float('nan')):.1f}x in mean time per plan); "
            f"{p['naive_same_plans']}/{p['naive_plans']} plans with the same steps as the "
            "library on the same (numpy) search; "
            f"{p['naive_decoder_calls_median']:.0f} decoder calls per plan (median).",
        ]
        if "library_numpy_median_ms_same_tests" in p:
            ms, x = p["library_numpy_median_ms_same_tests"], p["speedup_same_search"]
            lines[-1] += (
                f" The library on the numpy search took {ms:.1f} ms there: the table alone "
                f"gives {x:.1f}x, the compiled search the rest."
            )
    else:
        lines += ["", f"Decoder-in-the-loop A*: not measured ({p['naive']})."]
    if "agent_timing" in p:
        lines += ["", _agent_md(p["agent_timing"], p["agent"])]
    return lines


def _agent_md(a: dict, agent: str) -> str:
    t = a["test"]
    line = (
        f"The agent `{agent}` in a fresh interpreter: load {a['load_s']:.2f} s (after "
        f"{a['imports_s']:.1f} s of imports; {a['load_again_s']:.2f} s the second time). The test "
        f"`symjax plan` runs (task {t['task']}, {t['object']}, seed {t['seed']}, {t['backend']} "
        f"physics: object symbol, plan, {a['steps']} steps executed, {a['replans']} replans): "
        f"{a['plan_first_s']:.2f} s the first time in the process (tracing and compiling), "
        f"{a['plan_warm_s']:.2f} s warm, of which A* {a['planner_ms_warm']:.1f} ms."
    )
    if "cli_plan_s" in a:
        line += f" One `symjax plan` call, start to end: {a['cli_plan_s']:.1f} s."
    return line


def to_markdown(res: dict) -> str:
    parts = []
    for key, fn in (("collect", _collect_md), ("train", _train_md), ("plan", _plan_md)):
        if key in res:
            parts.append("\n".join(fn(res)))
    if "timing_s" in res:
        t = res["timing_s"]
        rows = [f"| {k} | {t[k]:.1f} |" for k in STAGES if k in t]
        parts.append(
            "\n".join(
                [
                    f"### end-to-end stages (`{res['timing_source']}`)",
                    "",
                    "| stage | s |",
                    "| --- | ---: |",
                ]
                + rows
            )
        )
    return "\n\n".join(parts)


def _write_alone(out: Path, name: str, res: dict, machine: str | None) -> dict:
    """A section that has a file of its own (eval, stages): res with the machine's name, written
    to out/name."""
    res = res | {"machine": machine or machine_name()}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / name, res, default=float)
    return res


def read_timing(results: str | Path) -> dict:
    """timing_s of a results.json (`symjax reproduce`), as floats."""
    res = json.loads(Path(results).read_text())
    if "timing_s" not in res:
        raise ValueError(f"{results}: no timing_s in this results.json")
    return {k: float(v) for k, v in res["timing_s"].items()}


def run_bench(
    what: str,
    cfg: Config,
    out: Path,
    machine: str | None = None,
    batches: list[int] | None = None,
    backends: list[str] | None = None,
    dataset: bool = True,
    agent: str | Path | None = None,
    data: str | Path | None = None,
    naive_tests: int = 30,
    results: str | Path | None = None,
    progress: bool = False,
    tests: int | None = None,
    counts: str = "paper",
) -> dict:
    """Measure `what` (collect | train | plan | all) and merge it into out/<machine>.json, keeping
    the sections not measured this time; rewrite out/<machine>.md from the merged result.
    `eval` writes out/eval.json alone (`agent`, `tests` per object and task); `stages` writes
    out/stages_<counts>.json alone (`agent`, its dataset `data`, preset `counts`' tests) and the
    stages' outputs into out/stages_<counts>/."""
    import jax

    from symjax.sim.backends import resolve_backend

    if what not in SECTIONS:
        raise ValueError(f"unknown bench {what!r}: choose one of {', '.join(SECTIONS)}")
    if what == "eval":
        from symjax.bench.eval import bench_eval

        over = {"plan": {"tests_per_object": tests}} if tests else None
        backend = resolve_backend(cfg.collect.backend)
        res = bench_eval(agent or EVAL_AGENT, backend, overrides=over)
        return _write_alone(out, "eval.json", res | {"cpus": os.cpu_count()}, machine)
    if what == "stages":
        from symjax.bench.stages import bench_stages

        if data is None:
            raise ValueError("bench stages needs --data: the dataset the agent was trained on")
        backend = resolve_backend(cfg.collect.backend)
        keep = out / f"stages_{counts}"
        res = bench_stages(agent or EVAL_AGENT, data, counts, backend, progress=progress, keep=keep)
        return _write_alone(out, f"stages_{counts}.json", res | {"outputs": str(keep)}, machine)
    machine = machine or machine_name()
    gpu = resolve_backend("auto") == "mjx"
    path = out / f"{machine}.json"
    res = read_json(path, {})
    res |= {
        "machine": machine,
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "devices": [str(d) for d in jax.devices()],
    }
    if what in ("collect", "all"):
        backends = backends or (["mjx", "cpu"] if gpu else ["cpu"])
        batches = batches or ([64, 256, 1024, 4096, 8192] if gpu else [16, 64, 256])
        res["preset"] = cfg.preset
        res["collect"] = bench_collect(cfg, batches, backends)
        if dataset:
            backend = "mjx" if gpu else "cpu"
            collect = dataclasses.replace(cfg.collect, backend=backend)
            res["dataset"] = bench_dataset(dataclasses.replace(cfg, collect=collect))
    if what in ("train", "all"):
        from symjax.bench.train import bench_train

        load = os.getloadavg()[0]
        res["train"] = bench_train(cfg) | {"load_avg_1m": load}
    if what in ("plan", "all"):
        from symjax.bench.plan import bench_plan

        load = os.getloadavg()[0]
        res["plan"] = bench_plan(cfg, agent, data, naive_tests, progress) | {"load_avg_1m": load}
    if what == "all" and results is not None:
        res["timing_s"], res["timing_source"] = read_timing(results), str(results)
    res["markdown"] = to_markdown(res)
    out.mkdir(parents=True, exist_ok=True)
    write_json(path, res, default=float)
    (out / f"{machine}.md").write_text(res["markdown"] + "\n")
    return res
