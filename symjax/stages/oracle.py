"""The planning ceiling: Tasks 1 and 2 with oracle parts in place of the learned ones, on the same
seeded tests, planner, execution loop and success rule as Table II.

Per task object, three rows to set beside the agent's own (Table II: the decoder's library executed
by the CNMP):
  ik      the decoder's library, each action symbol executed by exact IK as the exploration
          primitive its training interactions had (`IkController`): what the CNMP costs
  oracle  a library of the recorded interactions' mean effects per primitive x direction sector x
          lift band (`data_library`), executed by exact IK: what planning over averaged effects
          can reach at all
  simulator  no library and no learning: the simulator itself as the model (act.ceiling),
          greedy over exact-IK primitives on the first `ceiling.tests` tests: what the
          primitives can reach at all
Stage `oracle` of `symjax reproduce` (writes plan/oracle_results.json).
"""

from __future__ import annotations

from pathlib import Path

from symjax.act import ceiling
from symjax.act.oracle import IkController, data_library, symbol_table
from symjax.act.records import with_method
from symjax.act.run_tasks import object_symbol, run_stage
from symjax.config import Config
from symjax.io import write_json, write_jsonl
from symjax.stages.results import ORACLE_METHODS, TaskTable
from symjax.train.data import make_splits
from symjax.train.evaluate import symbols

METHODS = ORACLE_METHODS
TESTS = "oracle_tests.jsonl"  # every test's record (act.records)


def oracle_agents(cfg: Config, ds, agent) -> dict:
    """{"ik": (library, table), "oracle": (library, table)}: the libraries the two oracle rows plan
    over and what their action symbols stand for."""
    t = cfg.train
    rows = make_splits(ds, t.test_size, t.val_fraction, t.split_seed).train
    a = ds.arrays
    _, za = symbols(agent.trained, ds, rows, agent.seed_index)
    ik = symbol_table(za, a["primitive"][rows], a["params"][rows], 2**cfg.model.s_a)
    lib, table = data_library(
        a["effects"][rows],
        a["object"][rows],
        a["primitive"][rows],
        a["params"][rows],
        len(ds.objects),
        threshold=cfg.plan.support_threshold,
    )
    return {"ik": (agent.library, ik), "oracle": (lib, table)}


def main(
    cfg: Config,
    ds,
    agent,
    out: str | Path,
    backend: str = "auto",
    progress: bool = True,
    batching: str = "stage",
) -> dict:
    """The oracle rows (ik, oracle) and the simulator ceiling for every task object, on the
    dataset `ds` the agent was trained on -> out/oracle_results.json (`batching`:
    run_tasks.run_specs', "stage": every test of every object and row steps together)."""
    out = Path(out)
    parts = oracle_agents(cfg, ds, agent)
    # one controller per row, each call given its rows' objects (IkController.needs_shape)
    ik = {m: IkController(table, None, cfg.sim) for m, (_, table) in parts.items()}
    agents, methods = [], []
    for obj in cfg.plan.task_objects:
        agents.append((obj, object_symbol(agent.trained, obj, cfg), parts["ik"][0], ik["ik"]))
        methods.append("ik")
        if obj in ds.objects:  # the recorded library knows only the training objects
            agents.append((obj, ds.objects.index(obj), parts["oracle"][0], ik["oracle"]))
            methods.append("oracle")
    runs = run_stage(cfg, agents, backend, progress=progress, batching=batching)
    results, records = TaskTable(), []
    for (obj, *_), method, r in zip(agents, methods, runs, strict=True):
        results.add(obj, method, r)
        records += with_method(r["records"], method)
        if progress:
            e1 = results.tables["task1_error_cm"][obj][method]["mean"]
            s2 = results.tables["task2_success_pct"][obj][method]["mean"]
            print(
                f"[oracle] {obj:<8} {method:<7} task 1 {e1:6.2f} cm  task 2 {s2:5.1f} %",
                flush=True,
            )
    for obj in cfg.plan.task_objects:  # the ceiling of the primitives: no agent in it
        r = ceiling.run_tests(cfg, obj, backend)
        results.add(obj, "simulator", r)
        records += with_method(r["records"], "simulator")
        if progress:
            e1, s2 = r["task1_errors_cm"].mean(), 100 * r["task2_success"].mean()
            print(
                f"[oracle] {obj:<8} simulator task 1 {e1:6.2f} cm  task 2 {s2:5.1f} %", flush=True
            )
    res = {
        "preset": cfg.preset,
        "methods": list(METHODS),
        **results.to_json(),
        "tests_per_object": cfg.plan.tests_per_object,
        "simulator_tests": min(cfg.ceiling.tests, cfg.plan.tests_per_object),
        "runs": cfg.plan.runs,
    }
    write_jsonl(out / TESTS, records)
    write_json(out / "oracle_results.json", res)
    return res
