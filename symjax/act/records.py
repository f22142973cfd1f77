"""Per-test records of the evaluation stages: what each test asked, planned, executed and scored.

One JSON object per test (a line of the stage's `*tests.jsonl`, docs/experiments.md): task,
object, method, run, test (its index in the run's seeded set: `symjax plan --test K --run R`
replays it), start, goal, target (Task 2), the object symbol, every plan with the drift that
caused it, each executed step (z_a, t) with the position the library predicted and the one
measured, the step after which it stopped with its task done (Task 2: resting on the target)
where that came before its plan's end, the final position and the score (Task 1 error in cm,
Task 2 stacked or not).
"""

from __future__ import annotations

import numpy as np

DECIMALS = 4  # positions in m to 0.1 mm


def _xyz(p) -> list[float]:
    return np.round(np.asarray(p, np.float64), DECIMALS).tolist()


def _plans(ep) -> list[dict]:
    """The episode's plans (the first and every replan); empty for a policy that does not plan."""
    return [
        {
            "after_step": k,
            "drift_cm": None if drift is None else round(100 * float(drift), 2),
            "steps": [[int(z), int(t)] for z, t in res.steps],
            "predicted_distance_cm": round(100 * float(res.distance), 2),
            "expansions": int(res.expansions),
            "message": res.message,
        }
        for k, drift, res in getattr(ep, "plans", [])
    ]


def episode_records(result: dict, run: int) -> list[dict]:
    """The records of one run_task result of run `run` (its `tests`, `episodes` and scores),
    without the method, which the stage adds (`with_method`)."""
    tests, task = result["tests"], result["task"]
    out = []
    for k, ep in enumerate(result["episodes"]):
        rec = {
            "task": task,
            "object": result["object"],
            "run": run,
            "test": k,
            "start": _xyz(tests.start[k]),
            "goal": _xyz(tests.goal[k]),
        }
        if task == 2:
            rec["target_xy"] = _xyz(tests.target_xy[k])
            rec["target_height"] = float(tests.target_height[k])
        if getattr(ep, "z_o", None) is not None:
            rec["z_o"] = int(ep.z_o)
        rec["plans"] = _plans(ep)
        executed = getattr(ep, "executed", [])
        rec["steps"] = [
            {
                "z_a": int(z),
                "t": int(t),
                "predicted": _xyz(ep.predicted[i + 1]),
                "reached": _xyz(ep.positions[i + 1]),
            }
            for i, (z, t) in enumerate(executed)
        ]
        if getattr(ep, "stopped", None) is not None:  # the task's end state reached early
            rec["stopped_after_step"] = int(ep.stopped)
        rec["final"] = _xyz(ep.final)
        if task == 1:
            rec["error_cm"] = round(float(result["errors_cm"][k]), 3)
        else:
            rec["stacked"] = bool(result["success"][k])
        out.append(rec)
    return out


def with_method(records: list[dict], method: str) -> list[dict]:
    return [{"method": method} | r for r in records]
