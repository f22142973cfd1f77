"""Config values checked at the boundary, before any file is written: one ConfigError line each."""

from __future__ import annotations

import os

import numpy as np

from symjax.config import DP_OBS, Config

# the UR10e's tool reaches the table top, pointing down, between these distances from its base (m)
REACH = (0.30, 1.15)
# largest horizontal extent and height of an object (m): the depth camera sees a 27 cm square
# of table; the tool travels 25 cm above it with the pads hanging below
MAX_OBJECT = (0.27, 0.20)


MAX_PER_OBJECT = 1_000_000  # interactions per object: ~2 GB of dataset each
SEED_LIMIT = 2**31  # seeds become JAX keys and NumPy int64 columns


def row_bytes(cfg: Config) -> int:
    """Bytes of one interaction in memory (float32 depth, actions, effects, positions, start,
    parameters; int object, primitive and seed): training holds every row of the dataset."""
    s = cfg.sim
    return 4 * (s.depth_size**2 + s.T * (7 + 7 + 3) + 3 + 4) + 4 + 4 + 8


def machine_memory() -> int | None:
    """This machine's physical memory in bytes (None where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


class ConfigError(ValueError):
    """A config value that would give a wrong or empty run; the message names the field."""


def _positive(cfg: Config) -> list[tuple[str, float]]:
    """(dotted field, value) of every count or size that must be > 0."""
    s, c, t, n, p, d = cfg.sim, cfg.collect, cfg.train, cfg.cnmp, cfg.plan, cfg.dp
    return [
        ("sim.T", s.T), ("sim.duration_s", s.duration_s), ("sim.timestep", s.timestep),
        ("sim.distance", s.distance), ("sim.ik_iters", s.ik_iters),
        ("sim.depth_size", s.depth_size), ("sim.camera_height", s.camera_height),
        ("sim.camera_fovy", s.camera_fovy), ("sim.epilogue_points", s.epilogue_points),
        ("collect.per_object", c.per_object), ("collect.batch", c.batch),
        ("collect.shard_size", c.shard_size), ("model.s_o", cfg.model.s_o),
        ("model.s_a", cfg.model.s_a), ("model.d_model", cfg.model.d_model),
        ("model.n_heads", cfg.model.n_heads), ("model.n_layers", cfg.model.n_layers),
        ("model.tau", cfg.model.tau), ("train.epochs", t.epochs), ("train.lr", t.lr),
        ("train.batch_size", t.batch_size), ("train.test_size", t.test_size),
        ("train.checkpoint_every", t.checkpoint_every), ("cnmp.epochs", n.epochs),
        ("cnmp.lr", n.lr), ("cnmp.batch_size", n.batch_size), ("cnmp.n_targets", n.n_targets),
        ("cnmp.max_context", n.max_context), ("cnmp.min_std", n.min_std),
        ("cnmp.checkpoint_every", n.checkpoint_every), ("plan.d_max", p.d_max),
        ("plan.epsilon", p.epsilon), ("plan.max_expansions", p.max_expansions),
        ("plan.grid", p.grid), ("plan.tests_per_object", p.tests_per_object),
        ("plan.runs", p.runs), ("plan.fewshot_demos", p.fewshot_demos),
        ("plan.min_t", p.min_t), ("dp.epochs", d.epochs), ("dp.lr", d.lr),
        ("dp.batch_size", d.batch_size), ("dp.horizon", d.horizon),
        ("dp.n_obs_steps", d.n_obs_steps), ("dp.n_action_steps", d.n_action_steps),
        ("dp.train_steps", d.train_steps), ("dp.inference_steps", d.inference_steps),
        ("dp.checkpoint_every", d.checkpoint_every), ("dp.max_executions", d.max_executions),
        ("dp.execution_step", d.execution_step), ("dp.val_windows", d.val_windows),
    ]  # fmt: skip


def _ranges(cfg: Config) -> list[tuple[str, tuple[float, float]]]:
    s, p = cfg.sim, cfg.plan
    return [
        ("sim.workspace_x", s.workspace_x), ("sim.workspace_y", s.workspace_y),
        ("sim.lift_range", s.lift_range), ("plan.bounds_x", p.bounds_x),
        ("plan.bounds_y", p.bounds_y),
    ]  # fmt: skip


def check_values(cfg: Config) -> None:
    """Counts >= 1, sizes and rates > 0, ranges ordered, fractions in [0, 1), the workspace where
    the arm reaches; raises ConfigError naming the first field that fails."""
    for name, v in _positive(cfg):
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be > 0, got {v}")
    for name, (lo, hi) in _ranges(cfg):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ConfigError(f"{name} must be (low, high) with low < high, got ({lo}, {hi})")
    t, d = cfg.train, cfg.dp
    if not 0 <= t.stage1_epochs <= t.epochs:
        raise ConfigError(f"train.stage1_epochs must be in 0..train.epochs, got {t.stage1_epochs}")
    if not 0 <= t.val_fraction < 1:
        raise ConfigError(f"train.val_fraction must be in [0, 1), got {t.val_fraction}")
    if not t.seeds:
        raise ConfigError("train.seeds must name at least one seed")
    if len(set(t.seeds)) < len(t.seeds):
        twice = sorted({x for x in t.seeds if t.seeds.count(x) > 1})
        raise ConfigError(
            f"train.seeds repeats {', '.join(map(str, twice))}: a repeated seed trains the same "
            "network again, and the tests over seeds would count one run twice"
        )
    _check_seeds(cfg)
    if cfg.collect.per_object > MAX_PER_OBJECT:
        raise ConfigError(
            f"collect.per_object must be at most {MAX_PER_OBJECT:,} (about 2 kB a row on disk), "
            f"got {cfg.collect.per_object:,}"
        )
    names = [str(o) for o in cfg.collect.objects]
    if len(set(names)) < len(names):
        raise ConfigError(f"collect.objects names an object twice: {', '.join(names)}")
    for name, v in (("train.usage_weight", t.usage_weight), ("train.patience", t.patience),
                    ("train.usage_stage2", t.usage_stage2),
                    ("train.stage2_force_weight", t.stage2_force_weight),
                    ("cnmp.weight_decay", cfg.cnmp.weight_decay),
                    ("cnmp.imagined", cfg.cnmp.imagined),
                    ("dp.steps_per_epoch", d.steps_per_epoch)):  # fmt: skip
        if not (np.isfinite(v) and v >= 0):
            raise ConfigError(f"{name} must be >= 0, got {v}")
    if d.inference_steps > d.train_steps:
        raise ConfigError(
            f"dp.inference_steps ({d.inference_steps}) must not exceed dp.train_steps "
            f"({d.train_steps})"
        )
    if d.n_obs_steps - 1 + d.n_action_steps > d.horizon:
        raise ConfigError(
            f"dp.horizon ({d.horizon}) must cover dp.n_obs_steps - 1 + dp.n_action_steps"
        )
    if cfg.sim.duration_s < 0.5 * cfg.sim.T * cfg.sim.timestep:
        raise ConfigError(
            f"sim.duration_s ({cfg.sim.duration_s}) is shorter than one physics step per "
            f"control point (sim.T x sim.timestep = {cfg.sim.T * cfg.sim.timestep:g} s)"
        )
    s, p = cfg.sim, cfg.plan
    inside_x = p.bounds_x[0] <= s.workspace_x[0] and s.workspace_x[1] <= p.bounds_x[1]
    inside_y = p.bounds_y[0] <= s.workspace_y[0] and s.workspace_y[1] <= p.bounds_y[1]
    if not (inside_x and inside_y):
        raise ConfigError(
            f"plan.bounds x {p.bounds_x} y {p.bounds_y} must contain sim.workspace x "
            f"{s.workspace_x} y {s.workspace_y}, where tests start and end"
        )
    if not (np.isfinite(p.risk_weight) and p.risk_weight >= 0):
        raise ConfigError(f"plan.risk_weight must be a finite number >= 0, got {p.risk_weight}")
    for name, v, allowed in (
        ("plan.fewshot_rule", p.fewshot_rule, ("nll", "mse")),
        ("dp.sampler", d.sampler, ("ddpm", "ddim")),
        ("dp.obs", d.obs, DP_OBS),
        ("train.epoch_mode", t.epoch_mode, ("scan", "loop", "auto")),
    ):
        if v not in allowed:
            raise ConfigError(f"{name} must be one of {', '.join(allowed)}, got {v!r}")
    _check_reach(cfg)
    check_ceiling(cfg)


def _check_seeds(cfg: Config) -> None:
    """Every seed a whole number in [0, SEED_LIMIT)."""
    named = [("collect.seed", cfg.collect.seed), ("train.split_seed", cfg.train.split_seed),
             ("cnmp.seed", cfg.cnmp.seed), ("ceiling.seed", cfg.ceiling.seed),
             ("dp.seed", cfg.dp.seed)] + [("train.seeds", x) for x in cfg.train.seeds]  # fmt: skip
    for name, v in named:
        if not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v < SEED_LIMIT):
            raise ConfigError(f"{name} must be a whole number in 0..{SEED_LIMIT - 1}, got {v!r}")


def check_ceiling(cfg: Config) -> None:
    """The simulator planner's values (act.ceiling): counts, directions, carry heights."""
    c = cfg.ceiling
    for name, v, least in (("tests", c.tests, 1), ("n_dir", c.n_dir, 0), ("keep", c.keep, 1)):
        if not (isinstance(v, int) and v >= least):
            raise ConfigError(f"ceiling.{name} must be a whole number >= {least}, got {v!r}")
    if not (np.isfinite(c.tolerance) and c.tolerance >= 0):
        raise ConfigError(f"ceiling.tolerance must be >= 0 (m), got {c.tolerance}")
    if c.n_dir + len(c.aim) == 0:
        raise ConfigError("ceiling.n_dir and ceiling.aim leave no direction to try")
    if not np.isfinite(np.asarray(c.aim, float)).all():
        raise ConfigError(f"ceiling.aim must be finite angles (rad), got {c.aim}")
    lo, hi = cfg.sim.lift_range
    if not c.lifts or not all(lo <= v <= hi for v in c.lifts):
        raise ConfigError(
            f"ceiling.lifts must be carry heights within sim.lift_range [{lo}, {hi}], got {c.lifts}"
        )


def _check_reach(cfg: Config) -> None:
    """Every point of the workspace and of the planning bounds lies in the arm's reach."""
    for what, (x0, x1), (y0, y1) in (
        ("sim.workspace", cfg.sim.workspace_x, cfg.sim.workspace_y),
        ("plan.bounds", cfg.plan.bounds_x, cfg.plan.bounds_y),
    ):
        far = max(float(np.hypot(x, y)) for x in (x0, x1) for y in (y0, y1))
        near = float(np.hypot(np.clip(0.0, x0, x1), np.clip(0.0, y0, y1)))
        if x0 <= 0 or near < REACH[0] or far > REACH[1]:
            raise ConfigError(
                f"{what} x ({x0}, {x1}) y ({y0}, {y1}) leaves the arm's reach: the tool reaches "
                f"the table {REACH[0]}-{REACH[1]} m from the base, in front of it (x > 0)"
            )


def check_timestep(cfg: Config, model_timestep: float) -> None:
    """sim.timestep must be the MJCF's <option timestep> (the MJCF is what steps)."""
    if not np.isclose(cfg.sim.timestep, model_timestep, rtol=1e-9, atol=0):
        raise ConfigError(
            f"sim.timestep {cfg.sim.timestep} differs from the MJCF's <option timestep> "
            f"{model_timestep}: edit the MJCF or leave sim.timestep at {model_timestep}"
        )


def check_fits(cfg: Config, memory: int | None) -> None:
    """ConfigError unless cfg's dataset fits in `memory` bytes (this machine's: collect checks
    it before it writes anything), which training holds whole."""
    row, n_obj = row_bytes(cfg), max(len(cfg.collect.objects), 1)
    need = cfg.collect.per_object * n_obj * row
    if memory is not None and need > memory:
        fit = memory // (row * n_obj)
        raise ConfigError(
            f"collect.per_object = {cfg.collect.per_object:,} x {n_obj} objects is "
            f"{need / 1e9:.1f} GB in memory ({row:,} bytes a row), which training holds whole; "
            f"this machine has {memory / 1e9:.1f} GB: at most {fit:,} per object fit"
        )
