"""`symjax bench eval`: episodes per second of the `tasks` stage (Table II's tests of every seen
object) with per-scene batching (how the stages ran before) against stage batching (every
object, task and target height stepping together), each mode in a fresh interpreter: its first
pass pays for tracing and compiling, the second is warm; both must give the same results.

Run alone: python -m symjax.bench.eval AGENT_DIR --batching stage prints one mode's numbers as JSON
(what `bench_eval` runs in a fresh interpreter).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

MODES = ("scene", "stage")  # run_tasks.BATCHING: the old path first


def _pass(cfg, agent, backend: str, batching: str) -> dict:
    """One pass of the tasks stage's work after the load: object symbols, then every test."""
    from symjax.act.run_tasks import object_symbol, run_stage
    from symjax.sim.engine_base import physics_totals

    phys0, steps0 = physics_totals()
    t0 = time.perf_counter()
    objs = cfg.plan.task_objects
    agents = [(o, object_symbol(agent.trained, o, cfg), agent.library, agent.controller)
              for o in objs]  # fmt: skip
    res = run_stage(cfg, agents, backend, batching=batching)
    seconds = time.perf_counter() - t0
    phys, steps = (b - a for a, b in zip((phys0, steps0), physics_totals(), strict=True))
    n = sum(len(eps) for r in res for eps in r["episodes"].values()) * cfg.plan.runs
    per_test = {
        o: {"task1": r["task1_errors_cm"].tolist(), "task2": r["task2_success"].tolist()}
        for o, r in zip(objs, res, strict=True)
    }
    plan_s = sum(sum(r["plan_ms"]) for r in res) / 1000
    return {"s": seconds, "episodes": n, "episodes_per_s": n / seconds, "planner_s": plan_s,
            "physics_s": phys, "physics_steps": steps, "per_test": per_test}  # fmt: skip


def measure(agent_dir: str | Path, batching: str, backend: str = "cpu", passes: int = 2,
            overrides: dict | None = None) -> dict:  # fmt: skip
    """In this process: load the agent, then `passes` passes of the stage's tests with
    `batching` (the first cold, the rest warm). overrides: {section: {field: value}} on the
    agent's config (e.g. fewer tests)."""
    from symjax.api import load

    la = load(agent_dir)
    cfg = la.cfg
    for section, fields in (overrides or {}).items():
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section),
                                                                       **fields)})  # fmt: skip
    runs = [_pass(cfg, la.agent, backend, batching) for _ in range(passes)]
    return {"batching": batching, "preset": cfg.preset, "objects": list(cfg.plan.task_objects),
            "passes": runs}  # fmt: skip


def bench_eval(agent_dir: str | Path, backend: str = "cpu", passes: int = 2,
               overrides: dict | None = None) -> dict:  # fmt: skip
    """Both batching modes, each `measure`d in a fresh interpreter (no persistent XLA cache, so
    neither inherits the other's compiles), and whether they agree test by test."""
    out: dict = {"agent": str(agent_dir), "backend": backend, "load_avg_1m": os.getloadavg()[0]}
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    for mode in MODES:
        cmd = [sys.executable, "-m", "symjax.bench.eval", str(agent_dir), "--batching", mode,
               "--backend", backend, "--passes", str(passes),
               "--overrides", json.dumps(overrides or {})]  # fmt: skip
        r = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
        if r.returncode != 0:
            raise RuntimeError(f"bench eval ({mode}) failed: {r.stderr.strip()[-2000:]}")
        out[mode] = json.loads(r.stdout.strip().splitlines()[-1])
    old, new = (out[m]["passes"] for m in MODES)
    import numpy as np

    tests = sum(np.size(v) for per in old[0]["per_test"].values() for v in per.values())
    same = [p["per_test"] == old[0]["per_test"] for p in old + new]
    out |= {
        "preset": out["stage"]["preset"],
        "tests_compared": int(tests),
        "identical": all(same),
        "speedup_cold": new[0]["episodes_per_s"] / old[0]["episodes_per_s"],
        "speedup_warm": new[-1]["episodes_per_s"] / old[-1]["episodes_per_s"],
    }
    for p in old + new:  # the results were compared; the numbers are in plan/results.json
        del p["per_test"]
    out["markdown"] = to_markdown(out)
    return out


def to_markdown(res: dict) -> str:
    best = min((p for m in MODES for p in res[m]["passes"]), key=lambda p: p["s"])
    lines = [
        f"### evaluation (`tasks` stage, `{res['preset']}` tests, {res['backend']} physics)",
        "",
        "| batching | pass | episodes | s | episodes/s | planner s | physics s | physics steps/s |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for mode in MODES:
        for k, p in enumerate(res[mode]["passes"]):
            lines.append(
                f"| {mode} | {'cold' if k == 0 else 'warm'} | {p['episodes']} | {p['s']:.1f} | "
                f"{p['episodes_per_s']:.2f} | {p['planner_s']:.1f} | {p['physics_s']:.1f} | "
                f"{p['physics_steps'] / p['physics_s']:,.0f} |"
            )
    lines += [
        "",
        f"Stage batching: {res['speedup_cold']:.1f}x cold, {res['speedup_warm']:.1f}x warm; "
        f"{'identical' if res['identical'] else 'DIFFERENT'} results on all "
        f"{res['tests_compared']} tests. 1-min load average at the start: "
        f"{res['load_avg_1m']:.1f}.",
        "",
        f"The physics alone takes {best['physics_s']:.1f} s of the fastest pass's "
        f"{best['s']:.1f} s: at most {best['s'] / best['physics_s']:.1f}x more episodes per "
        "second without fewer or cheaper physics steps.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(prog="python -m symjax.bench.eval")
    p.add_argument("agent")
    p.add_argument("--batching", choices=MODES, default="stage")
    p.add_argument("--backend", default="cpu", choices=["auto", "cpu", "mjx", "mjx-warp"])
    p.add_argument("--passes", type=int, default=2)
    p.add_argument("--overrides", default="{}")
    args = p.parse_args()
    print(json.dumps(measure(args.agent, args.batching, args.backend, args.passes,
                             json.loads(args.overrides))))  # fmt: skip
