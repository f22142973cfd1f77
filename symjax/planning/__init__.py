"""Symbolic planning over the effect library: A* with partial executions (numpy, and a numba
kernel for the table search; no JAX)."""

from symjax.planning.astar import brute_force, plan
from symjax.planning.domain import PlanParams, PlanResult, execute_prediction

__all__ = ["PlanParams", "PlanResult", "brute_force", "execute_prediction", "plan"]
