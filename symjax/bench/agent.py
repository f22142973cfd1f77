"""`symjax bench plan`, agent part: how long an agent folder takes to load and to plan and execute
the one test `symjax plan` runs, cold (a fresh interpreter; one CLI call) and warm (the second call
in the same process).

Run alone: python -m symjax.bench.agent AGENT_DIR [--backend cpu] prints the in-process numbers
as JSON (what `bench_agent` runs in a fresh interpreter).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _plan_once(cfg, agent, task: int, obj: str, seed: int) -> dict:
    """The work of `symjax plan` after the load: object symbol, plan, execution of one test."""
    from symjax.act.run_tasks import object_symbol, run_task

    t0 = time.perf_counter()
    z_o = object_symbol(agent.trained, obj, cfg)
    res = run_task(cfg, task, obj, z_o, agent.library, agent.controller, 1, seed=seed,
                   backend=cfg.collect.backend)  # fmt: skip
    ep = res["episodes"][0]
    return {
        "s": time.perf_counter() - t0,
        "planner_ms": float(sum(ep.plan_ms)),
        "steps": len(ep.executed),
        "replans": ep.replans,
    }


def measure(agent_dir: str | Path, backend: str = "auto", task: int = 1, obj: str = "cube",
            seed: int = 0) -> dict:  # fmt: skip
    """In this process: the imports, load_agent twice and the plan command's work twice (the
    first pays for tracing and compiling, the second is warm), in seconds. The load is timed
    apart from the imports of the modules it uses (JAX, Flax and the models: seconds alone)."""
    t0 = time.perf_counter()
    import symjax.models.cnmp  # noqa: F401
    import symjax.train.ckpt  # noqa: F401
    import symjax.train.cnmp_loop  # noqa: F401
    import symjax.train.loop  # noqa: F401
    from symjax.act.agent import load_agent
    from symjax.sharding import use_compilation_cache

    cache = use_compilation_cache()  # as the console script does
    imports = time.perf_counter() - t0
    loads = []
    for _ in range(2):
        t0 = time.perf_counter()
        agent = load_agent(agent_dir)
        loads.append(time.perf_counter() - t0)
    cfg = agent.config
    cfg = dataclasses.replace(cfg, collect=dataclasses.replace(cfg.collect, backend=backend))
    first, second = (_plan_once(cfg, agent, task, obj, seed) for _ in range(2))
    return {
        "imports_s": imports,
        "load_s": loads[0],
        "load_again_s": loads[1],
        "plan_first_s": first["s"],
        "plan_warm_s": second["s"],
        "planner_ms_warm": second["planner_ms"],
        "steps": second["steps"],
        "replans": second["replans"],
        "test": {"task": task, "object": obj, "seed": seed, "backend": backend},
        "xla_cache": cache,
    }


def bench_agent(agent_dir: str | Path, backend: str = "auto", cli: bool = True) -> dict:
    """`measure` in a fresh interpreter (nothing imported or compiled before it), and, with
    `cli`, the wall time of one `symjax plan --agent agent_dir` call (interpreter start, imports,
    config checks, load, plan, execution), in seconds."""
    cmd = [sys.executable, "-m", "symjax.bench.agent", str(agent_dir), "--backend", backend]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"timing the agent failed: {r.stderr.strip().splitlines()[-1:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    if cli:
        preset = json.loads((Path(agent_dir) / "agent.json").read_text())["config"]["preset"]
        with tempfile.TemporaryDirectory() as tmp:
            cmd = ["symjax", "plan", "--agent", str(agent_dir), "--out", tmp, "--quiet"]
            cmd += ["--preset", preset, "--backend", backend]
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True, check=False)
            wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise RuntimeError(f"symjax plan failed: {r.stderr.strip()}")
        out["cli_plan_s"] = wall
    return out


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(prog="python -m symjax.bench.agent")
    p.add_argument("agent")
    p.add_argument("--backend", default="auto", choices=["auto", "cpu", "mjx", "mjx-warp"])
    args = p.parse_args()
    print(json.dumps(measure(args.agent, args.backend)))
