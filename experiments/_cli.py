"""The shared command line of the experiment scripts: --preset, --data, --out, --backend."""

from __future__ import annotations

import argparse


def experiment_args(description: str | None = None):
    """(config of --preset, parsed args with data, out, backend)."""
    from symjax.config import get_config

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--preset", default="quick", choices=["debug", "quick", "paper"])
    ap.add_argument("--data", required=True, help="dataset directory from `symjax collect`")
    ap.add_argument("--out", required=True)
    ap.add_argument("--backend", default="auto", choices=["auto", "cpu", "mjx"])
    ap.add_argument("--train-dir", default=None, help="reuse seed 0 of this `symjax train` run")
    args = ap.parse_args()
    return get_config(args.preset), args
