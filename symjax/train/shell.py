"""What every host training loop shares: metrics that a resume continues without duplicates."""

from __future__ import annotations

import json
from pathlib import Path


def truncate_metrics(path: Path, epoch: int) -> None:
    """Drop the lines of metrics.jsonl past `epoch`, the checkpoint being resumed from, so that
    the file holds each epoch once."""
    if path.exists():
        keep = [s for s in path.read_text().splitlines() if json.loads(s)["epoch"] <= epoch]
        path.write_text("".join(s + "\n" for s in keep))
