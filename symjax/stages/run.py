"""One run of the stages: config, output paths, the dataset and agent loaded once, JSON files."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from symjax.act.agent import Agent, AgentError, load_agent
from symjax.config import Config
from symjax.data.dataset import Dataset, load_dataset
from symjax.fingerprint import fingerprint
from symjax.io import read_json, write_json


class StageError(RuntimeError):
    """A stage that cannot run (e.g. an earlier stage's output is missing)."""


def _path(p: str | Path | None) -> Path | None:
    return None if p is None else Path(p)


@dataclasses.dataclass(frozen=True)
class Run:
    """Where one call of the stages reads and writes. Each part's folder is `out/<part>` unless
    given (`symjax cnmp --data D --train-dir T --out O` is data=D, train=T, plan=O).

    variants, seeds: the train stage's selection (None: the config's); baseline_objects: objects
    the baseline runs besides plan.task_objects (None: plan.novel_objects)."""

    cfg: Config
    out: Path
    progress: bool = True
    data_dir: Path | None = None
    train_dir: Path | None = None
    plan_dir: Path | None = None
    baseline_dir: Path | None = None
    ablation_dir: Path | None = None
    variants: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None
    baseline_objects: tuple[str, ...] | None = None
    _cache: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def at(
        cls,
        cfg: Config,
        out: str | Path,
        progress: bool = True,
        *,
        data: str | Path | None = None,
        train: str | Path | None = None,
        plan: str | Path | None = None,
        baseline: str | Path | None = None,
        ablation: str | Path | None = None,
        **selection,
    ) -> Run:
        """A Run rooted at `out`, with any part's folder given; selection: variants, seeds,
        baseline_objects."""
        parts = (_path(p) for p in (data, train, plan, baseline, ablation))
        return cls(cfg, Path(out), progress, *parts, **selection)

    @property
    def backend(self) -> str:
        return self.cfg.collect.backend

    @property
    def data(self) -> Path:
        return self.data_dir or self.out / "data"

    @property
    def train(self) -> Path:
        return self.train_dir or self.out / "train"

    @property
    def plan(self) -> Path:
        return self.plan_dir or self.out / "plan"

    @property
    def baseline(self) -> Path:
        return self.baseline_dir or self.out / "baseline"

    @property
    def ablation(self) -> Path:
        return self.ablation_dir or self.out / "ablation"

    def dataset(self) -> Dataset:
        """The dataset under `data`, loaded (and checked) once."""
        if "dataset" not in self._cache:
            self._cache["dataset"] = load_dataset(self.data)
        return self._cache["dataset"]

    def agent(self) -> Agent:
        """The agent folder plan/agent, loaded once; StageError when it is missing or was made
        under another config."""
        if "agent" not in self._cache:
            try:
                self._cache["agent"] = load_agent(self.plan / "agent", self.cfg)
            except AgentError as exc:
                raise StageError(f"{exc} (stage cnmp builds it)") from None
        return self._cache["agent"]

    def keep_agent(self, agent: Agent) -> None:
        """The agent the cnmp stage just built, for the stages after it."""
        self._cache["agent"] = agent

    def fingerprint(self, *sections: str) -> dict:
        """The config sections a part depends on and the dataset's content hash."""
        return fingerprint(self.cfg, sections, self.dataset().manifest)

    def write_json(self, path: str | Path, obj: Any) -> Path:
        """obj as JSON at path, atomically (symjax.io)."""
        return write_json(path, obj)

    def read_json(self, path: str | Path, missing: Any = None) -> Any:
        """The JSON at path; `missing` when there is none."""
        return read_json(path, missing)
