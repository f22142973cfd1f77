"""The do-nothing row of Tables II and III: each seeded test scored with the object at its start.

No simulation: the tests are the task stages' own (run r draws test seed r), the object rests at
the test's start, Task 1 scores its distance to the goal and Task 2 the project's success rule.
"""

from __future__ import annotations

import numpy as np

from symjax.act.tasks import Tests, make_tests, stacked
from symjax.config import Config
from symjax.sim.objects import resolve_object
from symjax.sim.scene import Scene, build_scene
from symjax.stages.stats import error_interval, success_interval, summary


def start_positions(tests: Tests, rest_z: float) -> np.ndarray:
    """[B, 3]: where each test's object rests before the robot moves."""
    return np.concatenate([tests.start, np.full((len(tests.start), 1), rest_z)], axis=1)


def do_nothing(cfg: Config, scene: Scene, runs: int, n: int) -> dict:
    """-> {"task1_errors_cm": [runs, n], "task2_success": [runs, n] bool} of the object of
    `scene` staying where runs x n tests (seeds 0..runs-1, drawn as `run_tests` draws them for
    this object) start."""
    rest_z = scene.rest_z
    t1 = [make_tests(cfg, 1, n, r, scene) for r in range(runs)]
    t2 = [make_tests(cfg, 2, n, r, scene) for r in range(runs)]
    return {
        "task1_errors_cm": np.stack(
            [100 * np.linalg.norm(start_positions(t, rest_z) - t.goal, axis=1) for t in t1]
        ),
        "task2_success": np.stack([stacked(start_positions(t, rest_z), t, rest_z) for t in t2]),
    }


def main(cfg: Config, objects) -> dict:
    """The do-nothing summaries of `objects` on cfg.plan's runs x tests_per_object tests ->
    {"task1_error_cm" | "task2_success_pct": {object: {mean, std, runs, n, ci95}}, "per_test"}."""
    res: dict = {"task1_error_cm": {}, "task2_success_pct": {}}
    per_test: dict = {"task1": {}, "task2": {}}
    for obj in objects:
        name = resolve_object(obj).name
        r = do_nothing(cfg, build_scene(obj), cfg.plan.runs, cfg.plan.tests_per_object)
        e, s = r["task1_errors_cm"], r["task2_success"]
        res["task1_error_cm"][name] = summary(e.mean(axis=1)) | error_interval(e)
        res["task2_success_pct"][name] = summary(100.0 * s.mean(axis=1)) | success_interval(s)
        per_test["task1"][name], per_test["task2"][name] = e.round(3).tolist(), s.tolist()
    return res | {"per_test": per_test}
