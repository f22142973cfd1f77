"""The Python way in: load an agent folder, run seeded Task 1 / Task 2 tests with it, categorise a
novel object. The same calls as `symjax plan` and `symjax fewshot` (docs/api.md).

    agent = load("results/quick/plan/agent")
    out = run_test(agent, task=1, obj="cube", seed=0)
    print(out.summary())
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from symjax.act.agent_meta import AgentError
from symjax.config import Config, from_dict
from symjax.io import read_json
from symjax.sim.objects import resolve_object

# symjax.api loads no JAX (`symjax.run_test` is importable without it: tests/test_api.py), so
# the modules that run the networks are imported in the calls that need them
if TYPE_CHECKING:
    from symjax.act.agent import Agent


@dataclasses.dataclass(frozen=True)
class LoadedAgent:
    """An agent folder loaded once: the agent (symjax.act.agent.Agent: effect network, library,
    CNMP controller) and the config recorded in its agent.json."""

    agent: Agent
    cfg: Config
    path: Path


@dataclasses.dataclass(frozen=True)
class Step:
    """One executed plan step: action symbol z_a cut at control point t, where the library
    predicted the object would end [3] (m) and where it did [3], and the commands sent
    [T + epilogue, 7] from the arm at home."""

    symbol: int
    t: int
    predicted: np.ndarray
    reached: np.ndarray
    ctrl: np.ndarray


@dataclasses.dataclass(frozen=True)
class Outcome:
    """One test: its start [3] and goal [3] (m), the object symbol planned with, the steps, the
    object's final position [3], and the score (Task 1: error_cm; Task 2: stacked)."""

    task: int
    object: str
    seed: int
    z_o: int
    start: np.ndarray
    goal: np.ndarray
    steps: tuple[Step, ...]
    final: np.ndarray
    replans: int
    plan_message: str
    error_cm: float | None = None
    stacked: bool | None = None

    @property
    def score(self) -> float | bool:
        """Task 1: error_cm; Task 2: stacked."""
        return self.error_cm if self.task == 1 else self.stacked

    def summary(self) -> str:
        """A few lines as `symjax plan` prints them."""
        lines = [
            f"{self.object}: task {self.task}, seed {self.seed}, z_o={self.z_o}, "
            f"goal {np.round(self.goal, 3)}",
            f"plan: {self.plan_message}; {len(self.steps)} steps, {self.replans} replans",
        ]
        for k, s in enumerate(self.steps):
            lines.append(
                f"  step {k}: z_a={s.symbol} t={s.t} predicted {np.round(s.predicted, 3)} "
                f"reached {np.round(s.reached, 3)}"
            )
        if self.task == 1:
            lines.append(f"error {self.error_cm:.2f} cm")
        else:
            lines.append("stacked" if self.stacked else "not stacked")
        return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class Category:
    """Few-shot categorisation of an object: its effect-matched and visual object symbols and the
    seen object each points to; `detail` is symjax.fewshot.categorise's whole dict."""

    object: str
    effect_symbol: int
    visual_symbol: int
    nearest_seen_by_effect: str
    nearest_seen_by_visual: str
    candidate_errors: dict
    detail: dict


def load(path: str | Path = "results/quick/plan/agent") -> LoadedAgent:
    """The agent in folder `path` (agent.json, library.npz, effect_net.npz, cnmp.npz), with the
    config it was made under. Raises symjax.act.agent.AgentError when the folder is missing or
    damaged."""
    from symjax.act.agent import load_agent  # JAX and Flax

    path = Path(path)
    agent = load_agent(path)
    cfg = getattr(agent, "config", None)
    if cfg is None:  # an Agent that does not carry its config: agent.json records it
        try:
            cfg = from_dict(read_json(path / "agent.json")["config"])
        except (OSError, ValueError, KeyError) as exc:
            raise AgentError(f"{path}/agent.json records no readable config ({exc})") from None
    return LoadedAgent(agent, cfg, path)


def object_symbol(agent: LoadedAgent, obj: str) -> int:
    """The object symbol z_o of `obj` (a name or an MJCF path) from its depth image through the
    agent's object encoder: the symbol the tests plan with."""
    from symjax.act.run_tasks import object_symbol as visual_symbol  # JAX

    return visual_symbol(agent.agent.trained, obj, agent.cfg)


def run_tests(
    agent: LoadedAgent,
    task: int = 1,
    obj: str = "cube",
    n: int = 1,
    seed: int = 0,
    z_o: int | None = None,
    backend: str = "auto",
) -> list[Outcome]:
    """n seeded tests of `task` (1: reposition, 2: stack) on `obj`, planned with object symbol
    z_o (default: object_symbol) and executed in simulation, as the stages run them
    (symjax.act.run_tasks.run_task; n = cfg.plan.tests_per_object and seed r: run r of the
    stages). backend: the physics (auto: mjx when JAX sees a GPU, else cpu)."""
    from symjax.act.run_tasks import run_task  # JAX

    name = resolve_object(obj).name  # unknown names fail before anything runs
    if task not in (1, 2):
        raise ValueError(f"task must be 1 or 2, got {task!r}")
    z = object_symbol(agent, obj) if z_o is None else int(z_o)
    a = agent.agent
    res = run_task(
        agent.cfg, task, obj, z, a.library, a.controller, n, seed=seed,
        backend=backend,
    )  # fmt: skip
    out = []
    for i, ep in enumerate(res["episodes"]):
        steps = tuple(
            Step(int(za), int(t), np.asarray(pred), np.asarray(meas), np.asarray(ctrl))
            for (za, t), pred, meas, ctrl in zip(
                ep.executed, ep.predicted[1:], ep.positions[1:], ep.ctrls, strict=True
            )
        )
        score = (
            {"error_cm": float(res["errors_cm"][i])}
            if task == 1
            else {"stacked": bool(res["success"][i])}
        )
        out.append(
            Outcome(
                task,
                name,
                seed,
                z,
                np.asarray(ep.positions[0]),
                np.asarray(ep.goal),
                steps,
                np.asarray(ep.final),
                ep.replans,
                ep.plan.message,
                **score,
            )  # fmt: skip
        )
    return out


def run_test(
    agent: LoadedAgent,
    task: int = 1,
    obj: str = "cube",
    seed: int = 0,
    z_o: int | None = None,
    backend: str = "auto",
) -> Outcome:
    """The one seeded test `symjax plan --task TASK --object OBJ --seed SEED` runs."""
    return run_tests(agent, task, obj, 1, seed, z_o, backend)[0]


def categorise(
    agent: LoadedAgent, obj: str, demos: int | None = None, seed: int = 0, backend: str = "auto"
) -> Category:
    """Few-shot categorisation of `obj` (e.g. a novel object: torus) from `demos` exploration
    interactions (default cfg.plan.fewshot_demos, the paper's 3), as `symjax fewshot`."""
    from symjax.fewshot import categorise as fewshot  # JAX

    name = resolve_object(obj).name
    n = demos or agent.cfg.plan.fewshot_demos
    res = fewshot(agent.cfg, agent.agent, obj, n, seed, backend)
    return Category(
        name,
        int(res["effect_symbol"]),
        int(res["visual_symbol"]),
        res["nearest_seen_by_effect"],
        res["nearest_seen_by_visual"],
        dict(res["candidate_errors"]),
        res,
    )
