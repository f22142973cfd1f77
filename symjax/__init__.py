"""symjax: object and action symbols from effect prediction, planning with them, and the
Diffusion Policy baseline, on JAX / MuJoCo.

The Python API (symjax.api, docs/api.md), imported on first use so that `import symjax` stays
cheap:

    agent = symjax.load("results/quick/plan/agent")       # an agent folder
    out = symjax.run_test(agent, task=1, obj="cube", seed=0)  # -> Outcome (steps, final, score)
    cat = symjax.categorise(agent, "torus")                 # -> Category (symbols, nearest seen)
    env = symjax.make_env(2, obj="cube", cfg=agent.cfg)     # Gymnasium, symjax/Task2-v0
"""

_API = (
    "load",
    "run_test",
    "run_tests",
    "categorise",
    "object_symbol",
    "LoadedAgent",
    "Outcome",
    "Step",
    "Category",
)

__all__ = [*_API, "make_env"]


def make_env(task: int, **kwargs):
    """The Gymnasium environment of Task `task` (1 | 2): gymnasium.make("symjax/Task{task}-v0",
    **kwargs); kwargs: symjax.envs.task_env.TaskEnv's (obj, preset, cfg, chunk, ...)."""
    from symjax.envs import make  # lazy: `import symjax` loads no Gymnasium (tests/test_api.py)

    return make(task, **kwargs)


def __getattr__(name: str):
    if name in _API:
        from symjax import api  # lazy: `import symjax` stays cheap (tests/test_api.py)

        return getattr(api, name)
    raise AttributeError(f"module 'symjax' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))
