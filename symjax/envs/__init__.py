"""Gymnasium environments of Task 1 and Task 2, registered when this package is imported:
`symjax/Task1-v0` and `symjax/Task2-v0` (symjax.envs.task_env.TaskEnv; docs/api.md)."""

import gymnasium as gym

ENV_IDS = {1: "symjax/Task1-v0", 2: "symjax/Task2-v0"}

for _task, _id in ENV_IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="symjax.envs.task_env:TaskEnv", kwargs={"task": _task})


def make(task: int, **kwargs) -> gym.Env:
    """gymnasium.make of Task `task`'s environment; kwargs: TaskEnv's (obj, preset, cfg, chunk,
    max_executions, n_tests, backend, depth)."""
    return gym.make(ENV_IDS[task], **kwargs)
