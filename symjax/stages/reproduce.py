"""`symjax reproduce`: every stage of the paper in order, each resumable, then results.json,
report.md, figures/ and config.json.

Stages and where they write (under --out):
  collect  data/                    the exploration dataset (resumes shard by shard)
  train    train/                   Table I: variants x seeds (resumes from checkpoints)
  cnmp     plan/agent, plan/cnmp_results.json   the agent: library + CNMP of the `ours` seed
                                    of lowest validation loss
  tasks    plan/results.json        Table II, ours (Task 1 and Task 2 on the seen objects)
  oracle   plan/oracle_results.json  the same tests with exact-IK execution and recorded-mean
                                    libraries in place of the learned parts (the ceiling)
  fewshot  plan/fewshot_results.json   Table III, effect matching vs visual symbols
  baseline baseline/results.json    Diffusion Policy on the seen and novel objects
  ablation ablation/results.json    action bits s_a in {4, 5, 6}
  videos   videos/*.gif             a few planned executions (skipped without OpenGL)
A finished stage is recorded in stages.json with its wall time and is not run again.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from symjax.config import Config, differences
from symjax.fingerprint import field_at
from symjax.io import read_json, write_json
from symjax.sim.backends import resolve_backend
from symjax.stages import outputs
from symjax.stages.registry import STAGES
from symjax.stages.report import assemble
from symjax.stages.run import Run, StageError

__all__ = ["STAGES", "StageError", "reproduce"]

# config fields that say how a run is executed, not what it computes
_EXECUTION_ONLY = ("devices",)
WORLD = "world.json"  # the MJCF files and tool paths a run's stages simulated


def _check_config(cfg: Config, out: Path) -> None:
    """Refuse to resume into a directory made with a different config (every field but those
    that only say how it runs); record the resolved config there otherwise."""
    path = out / "config.json"
    new = cfg.to_dict()
    old = read_json(path)
    if old is not None:
        if old.get("collect", {}).get("backend") == "auto":  # written before it was resolved
            old["collect"]["backend"] = new["collect"]["backend"]
        diff = [d for d in differences(old, new) if d not in _EXECUTION_ONLY]
        if diff:
            first = diff[0]
            a, b = field_at(old, first), field_at(new, first)
            more = f" (and {len(diff) - 1} more: {', '.join(diff[1:4])})" if len(diff) > 1 else ""
            raise StageError(
                f"{out} holds a run with {first} = {json.dumps(a)}, this call asks for "
                f"{json.dumps(b)}{more}; use another --out or the run's preset and overrides"
            )
    write_json(path, new)


def world_identity(cfg: Config) -> dict:
    """What every stage's numbers depend on outside the config: the sha256 of each MJCF file
    the run simulates (world, arm, seen and novel objects, the stacking target) and the version
    of the exploration tool paths."""
    from symjax.sim.objects import MJCF_DIR, ObjectSpec
    from symjax.sim.primitives import VERSION
    from symjax.sim.scene import file_hashes

    target = ObjectSpec("target", MJCF_DIR / "objects" / "target.xml")
    objects = (*cfg.collect.objects, *cfg.plan.novel_objects, target)
    return {"files": file_hashes(objects), "primitives": VERSION}


def _check_world(cfg: Config, out: Path) -> None:
    """Refuse to resume into a directory whose finished stages simulated other MJCF files or
    other tool paths (an edited object, a new push path); record them otherwise."""
    path = out / WORLD
    new, old = world_identity(cfg), read_json(path)
    state = read_json(out / "stages.json") or {}
    if old is None and any(v.get("done") for v in state.values() if isinstance(v, dict)):
        raise StageError(
            f"{out} holds stages finished before symjax recorded the MJCF files they simulated "
            f"({WORLD}): reproduce into another --out"
        )
    if old is not None and old != new:
        files = sorted(
            k
            for k in set(old.get("files", {})) | set(new["files"])
            if old.get("files", {}).get(k) != new["files"].get(k)
        )
        what = f"other MJCF files ({', '.join(files[:4])})" if files else "other tool paths"
        raise StageError(
            f"{out} holds a run made with {what} than this checkout's: use another --out"
        )
    write_json(path, new)


def _missing_data(run: Run, state: dict, name: str) -> StageError:
    done = state.get("collect", {}).get("done")
    return StageError(
        f"stage {name} needs the dataset {run.data}, which is missing"
        + (
            " although stages.json marks collect done (a folder of committed "
            "results holds no data): reproduce into another --out"
            if done
            else ": run the collect stage first"
        )
    )


def run_stages(run: Run, names: list[str]) -> None:
    """The stages `names` in order, skipping those stages.json marks done; each finished one is
    recorded there with its wall time. Stages after `cnmp` load the run's agent (plan/agent);
    none of them trains it again."""
    state_path = run.out / "stages.json"
    state = run.read_json(state_path, {})
    outputs.verify(run.out, state)
    for name in names:
        stage = STAGES[name]
        gone = outputs.missing(run.out, state.get(name, {}))
        if gone:
            print(f"[reproduce] {name}: {gone[0]} is gone; running the stage again", flush=True)
        elif state.get(name, {}).get("done"):
            print(f"[reproduce] {name}: done earlier ({state[name]['seconds']:.0f} s)")
            continue
        if stage.needs_data and not (run.data / "manifest.json").exists():
            raise _missing_data(run, state, name)
        print(f"[reproduce] {name} ...", flush=True)
        t0 = time.perf_counter()
        res = stage.run(run)
        seconds = time.perf_counter() - t0
        state[name] = {"done": True, "seconds": seconds, **stage.record(res, seconds)}
        state[name]["sha256"] = outputs.record(run.out, name)
        run.write_json(state_path, state)
        print(f"[reproduce] {name}: {state[name]['seconds']:.0f} s", flush=True)


def reproduce(
    cfg: Config,
    out: str | Path,
    backend: str = "auto",
    stages=None,
    progress: bool = True,
) -> dict:
    """Run `stages` (default: all, in order) into out/, then assemble results.json and
    report.md from every finished stage. -> the assembled results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stages = list(stages or STAGES)
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise StageError(f"unknown stage(s) {unknown}: choose from {', '.join(STAGES)}")
    backend = resolve_backend(backend)
    cfg = dataclasses.replace(cfg, collect=dataclasses.replace(cfg.collect, backend=backend))
    _check_config(cfg, out)
    _check_world(cfg, out)
    t0 = time.perf_counter()
    run_stages(Run.at(cfg, out, progress), [s for s in STAGES if s in stages])
    results = assemble(cfg, out)
    print(f"[reproduce] report: {out / 'report.md'} ({time.perf_counter() - t0:.0f} s this call)")
    return results
