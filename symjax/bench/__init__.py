"""`symjax bench`: speed on the current machine (collect, train, plan), as JSON and markdown."""

from symjax.bench.collect import machine_name
from symjax.bench.report import run_bench

__all__ = ["machine_name", "run_bench"]
