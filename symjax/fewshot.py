"""Few-shot object symbols: effect matching over a handful of demonstrations, and the visual symbol.

Effect matching (the paper's "Few-Shot Object Generalization"): explore the novel object a few
times with the training procedure, take each demonstration's z_a from the trained action encoder,
decode (z_o, z_a) for every object symbol in use on the training data, and assign the z_o whose
predicted effect trajectories are closest to the observed ones. The error is the standardised
MSE with motion, force and contact weighing one third each (`modality_mse`), so that grasp
affordances count as much as motion; the position-only error in cm is reported beside it. The
demonstrations take the primitives in turn (push, pick-X, pick-Y), so three of them meet both
grasps: random primitives leave one out more often than not.
"""

from __future__ import annotations

import dataclasses
import zlib

import jax.numpy as jnp
import numpy as np

from symjax.config import Config
from symjax.models.bottleneck import bits_to_int, int_to_bits
from symjax.sim.backends import make_engine
from symjax.sim.explore import explore, row_seeds
from symjax.sim.objects import resolve_object
from symjax.sim.primitives import PRIMITIVES
from symjax.sim.recorder import effects, readings
from symjax.sim.scene import build_scene
from symjax.train.inference import Trained, symbol_of_logits, visual_logits

DEMO_SEED_OFFSET = 7  # demonstrations never reuse a training row's seed (base seed + 7)


def demo_object_index(name: str) -> int:
    """A stable per-name index for the demonstrations' row seeds (user files included)."""
    return 100 + zlib.crc32(name.encode()) % 900


def demo_primitives(n: int, cover: bool) -> np.ndarray | None:
    """The primitive of each of n demonstrations: push, pick-X, pick-Y in turn when `cover` (so
    that three demonstrations meet every grasp affordance), else None (each drawn at random)."""
    return np.arange(n, dtype=np.int32) % len(PRIMITIVES) if cover else None


def demonstrations(cfg: Config, obj: str, n: int, seed: int = 0, backend: str = "auto") -> dict:
    """n exploration interactions of `obj` (name or MJCF path), collected like the training data
    (placement and direction at random; the primitives in turn when cfg.plan.fewshot_cover) ->
    dataset-style arrays (depth, actions, effects, positions, init_pos, ...)."""
    if n < 1:
        raise ValueError(f"few-shot needs at least one demonstration, got {n}")
    spec = resolve_object(obj)
    scene = build_scene(obj)
    base = cfg.collect.seed + DEMO_SEED_OFFSET + seed
    seeds = row_seeds(base, demo_object_index(spec.name), 0, n)
    engine = make_engine(scene, cfg.sim.n_sub, backend)
    try:
        prims = demo_primitives(n, cfg.plan.fewshot_cover)
        return explore(scene, engine, cfg.sim, seeds, batch=n, primitives=prims)
    finally:
        engine.close()


@dataclasses.dataclass(frozen=True)
class Match:
    """Effect matching of one object: the error of every candidate symbol and the choice."""

    candidates: np.ndarray  # [K] object symbols in use on the training data
    errors: np.ndarray  # [K] mean standardised MSE over the demonstrations
    position_errors_cm: np.ndarray  # [K] mean L1 position error (cm), for the report
    z_a: np.ndarray  # [n] action symbols of the demonstrations

    @property
    def symbol(self) -> int:
        return int(self.candidates[np.argmin(self.errors)])


MODALITIES = (slice(0, 3), slice(3, 6), slice(6, 7))  # position, force, contact channels


def modality_mse(diff: np.ndarray) -> np.ndarray:
    """Mean squared standardised error [K] of diff [K, n, T, 7] with each modality counting
    equally: the mean over position, force and contact of each one's mean over its channels,
    time and demonstrations (contact, one channel of seven, weighs as much as motion)."""
    return np.mean([(diff[..., m] ** 2).mean(axis=(1, 2, 3)) for m in MODALITIES], axis=0)


def effect_match(trained: Trained, demos: dict, candidates, seed_index: int = 0) -> Match:
    """Assign the candidate z_o whose decoded effects best match the demonstrations' effects."""
    candidates = np.asarray(sorted(int(c) for c in candidates))
    if not len(candidates):
        raise ValueError("effect matching needs at least one candidate object symbol")
    _, _, za = trained.predict(demos["depth"], demos["actions"])
    za_bits = jnp.asarray(za[seed_index])  # [n, s_a]
    n, s_o = len(za_bits), trained.cfg.model.s_o
    zo_bits = int_to_bits(jnp.asarray(candidates), s_o)  # [K, s_o]
    pred = trained.model(seed_index).decode(
        jnp.broadcast_to(zo_bits[:, None], (len(candidates), n, s_o)),
        jnp.broadcast_to(za_bits[None], (len(candidates), n, za_bits.shape[-1])),
    )  # [K, n, T, 7] standardised
    norm = trained.norm
    target = (demos["effects"] - norm.effect_mean) / norm.effect_std
    pred = np.asarray(pred)
    mse = modality_mse(pred - target[None])
    pos = pred[..., :3] * norm.effect_std[:3] + norm.effect_mean[:3]
    pos_cm = 100 * np.abs(pos - demos["effects"][None, ..., :3]).sum(-1).mean(axis=(1, 2))
    return Match(candidates, mse, pos_cm, np.asarray(bits_to_int(za_bits)))


def nearest_with_symbol(symbol: int, seen: dict[str, int], distance: dict[str, float]) -> str:
    """The seen object closest by `distance` among those that carry `symbol` (all if none does)."""
    pool = [o for o, z in seen.items() if z == symbol] or list(seen)
    return min(pool, key=lambda o: distance[o])


def categorise(
    cfg: Config, agent, obj: str, n_demos: int = 3, seed: int = 0, backend: str = "auto"
) -> dict:
    """Effect and visual symbols of `obj`, with the seen object each points to.

    nearest_seen_by_effect: among the seen objects carrying the effect symbol, the one whose own
    effects under the same demonstration actions (replayed in simulation) are closest;
    nearest_seen_by_visual: among those carrying the visual symbol, the one with the closest
    object-encoder logits."""
    trained, seen = agent.trained, agent.seen_symbols
    demos = demonstrations(cfg, obj, n_demos, seed, backend)
    match = effect_match(trained, demos, sorted(set(seen.values())))
    norm = trained.norm
    replay = {}
    for name in seen:
        scene = build_scene(name)
        engine = make_engine(scene, cfg.sim.n_sub, backend)
        try:
            qpos = np.stack([scene.home_qpos(p[:2]) for p in demos["init_pos"]])
            rec = readings(
                scene, engine.run(qpos, demos["actions"]).sensordata, cfg.sim.contact_threshold
            )
        finally:
            engine.close()
        diff = (effects(rec) - demos["effects"]) / norm.effect_std
        replay[name] = float(modality_mse(diff[None])[0])
    names = list(seen)
    logits = visual_logits(trained, cfg, [obj, *names])
    visual = int(symbol_of_logits(logits[0]))
    vis_dist = {o: float(np.linalg.norm(logits[0] - logits[1 + k])) for k, o in enumerate(names)}
    return {
        "effect_symbol": match.symbol,
        "visual_symbol": visual,
        "nearest_seen_by_effect": nearest_with_symbol(match.symbol, seen, replay),
        "nearest_seen_by_visual": nearest_with_symbol(visual, seen, vis_dist),
        # the seen objects that carry each symbol: none for a symbol no seen object has, whose
        # nearest seen object is then only the closest look
        "effect_symbol_carriers": sorted(o for o, z in seen.items() if z == match.symbol),
        "visual_symbol_carriers": sorted(o for o, z in seen.items() if z == visual),
        "candidate_errors": {
            int(c): float(e) for c, e in zip(match.candidates, match.errors, strict=True)
        },
        "candidate_position_errors_cm": {
            int(c): float(e)
            for c, e in zip(match.candidates, match.position_errors_cm, strict=True)
        },
        "demo_action_symbols": match.z_a.tolist(),
        "replay_error_by_seen_object": replay,
        "seen_object_symbols": seen,
        "demos": n_demos,
    }
