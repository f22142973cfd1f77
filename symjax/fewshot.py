"""Few-shot object symbols: effect matching over a handful of demonstrations, and the visual symbol.

Effect matching (the paper's "Few-Shot Object Generalization"): explore the novel object a few
times with the training procedure, take each demonstration's z_a from the trained action encoder,
decode (z_o, z_a) for every object symbol in use on the training data, and assign the z_o under
which the observed effect trajectories are most likely. Each cell (z_o, z_a) predicts a mean (the
decoder) and a spread (the agent's residual variance on its training rows, `symjax.spread`); the
score is the Gaussian negative log-likelihood of the standardised effects with motion, force and
contact weighing one third each (`modality_nll`), so that a symbol covering two behaviours, whose
mean lies between them, pays for its wide spread instead of winning by being vague. An agent saved
without a spread falls back to the standardised MSE (`modality_mse`), the rule before. The margin
is the mean over demonstrations of the runner-up's score minus the winner's; it is within noise
(`ambiguous`) when no larger than its standard error over the demonstrations. The position-only
error in cm is reported beside it. The demonstrations take the primitives in turn (push, pick-X,
pick-Y), so three of them meet both grasps: random primitives leave one out more often than not.
"""

from __future__ import annotations

import dataclasses
import warnings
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
    """Effect matching of one object: every candidate symbol's score and the choice."""

    candidates: np.ndarray  # [K] object symbols in use on the training data
    scores: np.ndarray  # [K, n] per-demonstration score of the rule (lower is better)
    errors: np.ndarray  # [K] mean standardised MSE over the demonstrations (whatever the rule)
    position_errors_cm: np.ndarray  # [K] mean L1 position error (cm), for the report
    z_a: np.ndarray  # [n] action symbols of the demonstrations
    rule: str  # "nll" (mean and spread) or "mse" (mean only: an agent without a spread)
    residuals: np.ndarray | None = None  # [K, n, T, 7] standardised predicted - recorded

    @property
    def score(self) -> np.ndarray:
        """[K] the rule's score over all demonstrations."""
        return self.scores.mean(axis=1)

    @property
    def symbol(self) -> int:
        return int(self.candidates[np.argmin(self.score)])

    @property
    def runner_up(self) -> int | None:
        return int(self.candidates[np.argsort(self.score)[1]]) if len(self.candidates) > 1 else None

    @property
    def margin(self) -> tuple[float, float]:
        """(margin, noise): the mean over demonstrations of the runner-up's score minus the
        winner's, and its standard error over them (inf for one demonstration; margin inf and
        noise 0 for one candidate)."""
        if len(self.candidates) < 2:
            return float("inf"), 0.0
        best, second = np.argsort(self.score)[:2]
        d = self.scores[second] - self.scores[best]
        noise = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("inf")
        return float(d.mean()), float(noise)

    @property
    def ambiguous(self) -> bool:
        """The margin is within noise: no larger than its standard error."""
        m, noise = self.margin
        return bool(m <= noise)


MODALITIES = (slice(0, 3), slice(3, 6), slice(6, 7))  # position, force, contact channels


def modality_mean(x: np.ndarray) -> np.ndarray:
    """[K, n] of per-element values x [K, n, T, 7]: the mean over position, force and contact of
    each one's mean over its channels and time (contact, one channel of seven, weighs as much
    as motion)."""
    return np.mean([x[..., m].mean(axis=(2, 3)) for m in MODALITIES], axis=0)


def modality_mse(diff: np.ndarray) -> np.ndarray:
    """Mean squared standardised error [K] of diff [K, n, T, 7], modalities weighing equally."""
    return modality_mean(diff**2).mean(axis=1)


def modality_nll(diff: np.ndarray, var: np.ndarray) -> np.ndarray:
    """Gaussian negative log-likelihood [K, n] of standardised residuals diff [K, n, T, 7] under
    per-channel variances var [K, n, 7] (constant over time), modalities weighing equally."""
    v = var[:, :, None]
    return modality_mean(0.5 * (diff**2 / v + np.log(2 * np.pi * v)))


def rule_scores(diff: np.ndarray, var: np.ndarray | None) -> tuple[str, np.ndarray]:
    """(rule, per-demonstration scores [K, n]) of residuals diff [K, n, T, 7]: the Gaussian NLL
    under var [K, n, 7], or the MSE when var is None."""
    if var is None:
        return "mse", modality_mean(diff**2)
    return "nll", modality_nll(diff, var)


def effect_match(
    trained: Trained, demos: dict, candidates, seed_index: int = 0, spread: np.ndarray | None = None
) -> Match:
    """Assign the candidate z_o under whose decoded effects the demonstrations' effects are most
    likely (spread [2^s_o, 2^s_a, 7]: the residual variances; None: the smallest MSE)."""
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
    diff = pred - target[None]
    z_a = np.asarray(bits_to_int(za_bits))
    var = None if spread is None else np.asarray(spread)[candidates[:, None], z_a[None]]
    rule, scores = rule_scores(diff, var)
    pos = pred[..., :3] * norm.effect_std[:3] + norm.effect_mean[:3]
    pos_cm = 100 * np.abs(pos - demos["effects"][None, ..., :3]).sum(-1).mean(axis=(1, 2))
    return Match(candidates, scores, modality_mse(diff), pos_cm, z_a, rule, diff)


def nearest_with_symbol(symbol: int, seen: dict[str, int], distance: dict[str, float]) -> str:
    """The seen object closest by `distance` among those that carry `symbol` (all if none does)."""
    pool = [o for o, z in seen.items() if z == symbol] or list(seen)
    return min(pool, key=lambda o: distance[o])


def replay_errors(cfg: Config, demos: dict, objects, norm, backend: str = "auto") -> dict:
    """{object: standardised MSE (modalities equal) between its own effects under the
    demonstrations' actions and placements, replayed in simulation, and the demonstrations'}."""
    out = {}
    for name in objects:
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
        out[name] = float(modality_mse(diff[None])[0])
    return out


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
    spread = getattr(agent, "spread", None) if cfg.plan.fewshot_rule == "nll" else None
    if spread is None and cfg.plan.fewshot_rule == "nll":
        warnings.warn(
            "the agent has no effect spread (saved before it was recorded): effect matching "
            "falls back to the mean-only MSE, which favours a symbol covering two behaviours",
            stacklevel=2,
        )
    match = effect_match(trained, demos, sorted(set(seen.values())), spread=spread)
    margin, noise = match.margin
    replay = replay_errors(cfg, demos, seen, trained.norm, backend)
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
        # the rule, its score per candidate, and how clearly the winner beat the runner-up
        "match_rule": match.rule,
        "candidate_scores": {
            int(c): float(e) for c, e in zip(match.candidates, match.score, strict=True)
        },
        "runner_up_symbol": match.runner_up,
        "match_margin": margin if np.isfinite(margin) else None,  # None: one candidate
        "match_margin_noise": noise if np.isfinite(noise) else None,  # None: one demonstration
        "match_ambiguous": match.ambiguous,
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
