"""Physics engines kept for the process: one per set of scenes that share a state layout."""

from __future__ import annotations

from symjax.sim.backends import make_engine, resolve_backend
from symjax.sim.scene import Scene

# (backend, n_sub, ids of the scenes) -> (the scenes, kept so that their ids stay unique; engine)
_ENGINES: dict = {}


def _layout(scene: Scene) -> tuple:
    """What scenes must share to run in one engine (engine_base._as_scenes): state and sensors."""
    m = scene.m
    return m.nq, m.nv, m.nsensordata, tuple(sorted(scene.sensors.items()))


def cached_engine(scenes: tuple[Scene, ...], n_sub: int, backend: str = "auto"):
    """The engine of these scenes (one state layout), built on the first call and kept: building
    one costs MuJoCo data per thread (cpu) or a compile (mjx)."""
    kind = resolve_backend(backend)
    key = (kind, n_sub, tuple(id(s) for s in scenes))
    if key not in _ENGINES:
        _ENGINES[key] = (scenes, make_engine(list(scenes), n_sub, kind))
    return _ENGINES[key][1]


def stage_engines(scenes: list[Scene], n_sub: int, backend: str = "auto") -> list[tuple]:
    """Per scene of `scenes` (repeats allowed): (engine, its index among the engine's scenes),
    one cached engine per state layout (Task 1's scenes without a target block, Task 2's with)."""
    distinct = list({id(s): s for s in scenes}.values())
    by_layout: dict = {}
    for s in distinct:
        by_layout.setdefault(_layout(s), []).append(s)
    place = {}
    for group in by_layout.values():
        engine = cached_engine(tuple(group), n_sub, backend)
        place.update({id(s): (engine, i) for i, s in enumerate(group)})
    return [place[id(s)] for s in scenes]


def close_all() -> None:
    """Closes and forgets every cached engine (their thread pools)."""
    while _ENGINES:
        _, (_, engine) = _ENGINES.popitem()
        engine.close()
