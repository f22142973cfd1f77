"""The files each stage writes for later calls to read, and their sha256 in stages.json."""

from __future__ import annotations

from pathlib import Path

from symjax.io import DamagedFile, sha256

# under a run's --out; the agent folder and the datasets check themselves (docs/integrity.md)
OUTPUTS = {
    "train": ("train/results.json",),
    "cnmp": ("plan/cnmp_results.json",),
    "tasks": ("plan/results.json", "plan/tests.jsonl"),
    "oracle": ("plan/oracle_results.json", "plan/oracle_tests.jsonl"),
    "fewshot": ("plan/fewshot_results.json", "plan/fewshot_tests.jsonl"),
    "baseline": ("baseline/results.json", "baseline/tests.jsonl"),
    "ablation": ("ablation/results.json",),
}


def record(out: Path, name: str) -> dict[str, str]:
    """{file: sha256} of the outputs stage `name` left in out/ (what stages.json keeps)."""
    return {f: sha256(out / f) for f in OUTPUTS.get(name, ()) if (out / f).is_file()}


def missing(out: Path, entry: dict) -> list[str]:
    """The recorded outputs of a finished stage's stages.json entry that are no longer there."""
    return [f for f in entry.get("sha256", {}) if not (out / f).exists()]


def verify(out: Path, stages: dict) -> None:
    """DamagedFile naming the first output of a finished stage whose bytes are not those its
    stage wrote (entries without hashes, written before they were recorded, are not checked)."""
    for name, entry in stages.items():
        if not (isinstance(entry, dict) and entry.get("done")):
            continue
        for f, want in (entry.get("sha256") or {}).items():
            path = out / f
            if path.exists() and sha256(path) != want:
                raise DamagedFile(
                    f"{path} does not match the sha256 that {out / 'stages.json'} recorded when "
                    f"the {name} stage wrote it (edited or damaged): delete it and run the same "
                    "command again (the stage runs again)"
                )
