"""Symbolic planning over the effect library: A* with partial executions (a plain numpy search,
and a numba kernel that returns its plans; no JAX)."""

from symjax.planning.astar import ENGINES, plan, resolve_engine
from symjax.planning.domain import PlanParams, PlanResult, execute_prediction

__all__ = ["ENGINES", "PlanParams", "PlanResult", "execute_prediction", "plan", "resolve_engine"]
