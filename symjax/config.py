"""Frozen dataclass configs, one tree, with the `debug` / `quick` / `paper` presets."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

SEEN_OBJECTS = ("ball", "cube", "block_x", "block_y", "block_z")
NOVEL_OBJECTS = ("torus", "t_block", "cylinder", "u_block", "wide_block")
DP_OBS = ("image", "lowdim")  # the Diffusion Policy's observation variants


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """World, exploration primitives and recording."""

    T: int = 50  # control points per primitive (one number for the whole pipeline)
    duration_s: float = 5.0  # one primitive, physics time
    timestep: float = 0.002  # must equal the MJCF's <option timestep>
    # where objects are placed for exploration, and where the planning tests happen (m)
    workspace_x: tuple[float, float] = (0.40, 0.90)
    workspace_y: tuple[float, float] = (-0.30, 0.30)
    distance: float = 0.20  # push / carry distance (m)
    lift_range: tuple[float, float] = (0.05, 0.20)  # carry height of a pick-and-place (m)
    ik_iters: int = 30  # damped least-squares iterations per IK solve
    contact_threshold: float = 0.5  # N on a pad's inner face that counts as contact
    depth_size: int = 64  # side of the object's depth image (px)
    camera_height: float = 0.5  # m above the table, looking down at the object
    camera_fovy: float = 30.0  # degrees: a 27 cm square of table at 0.5 m
    epilogue_points: int = 15  # partial execution: open, lift straight up, settle (control points)

    @property
    def n_sub(self) -> int:
        """Physics steps per control interval."""
        return max(1, round(self.duration_s / (self.T * self.timestep)))


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """Random exploration: which objects, how many interactions, how they are batched and
    sharded."""

    objects: tuple[str, ...] = SEEN_OBJECTS  # object names or MJCF paths to explore
    per_object: int = 200  # interactions per object
    batch: int = 100  # interactions per physics call (raise on a GPU)
    shard_size: int = 100  # rows per shard; a shard never mixes objects
    seed: int = 0  # of the exploration draws (objects' poses, primitives, parameters)
    backend: str = "auto"  # auto | cpu | mjx


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Effect-prediction network: encoders, binary bottlenecks, decoder."""

    s_o: int = 3  # object symbol bits
    s_a: int = 5  # action symbol bits
    cnn_channels: tuple[int, ...] = (16, 32, 64, 64)  # stride-2 3x3 convs on the 64x64 depth image
    d_model: int = 64  # action Transformer width
    n_heads: int = 4  # attention heads of the action Transformer
    n_layers: int = 2  # Transformer layers
    fc_hidden: tuple[int, ...] = (256, 128)  # the fully-connected action-encoder variant
    decoder_hidden: tuple[int, ...] = (128, 256)  # effect decoder's hidden widths
    tau: float = 1.0  # Gumbel-sigmoid temperature (paper: 1)
    # the Transformer action encoder also embeds each control point's change from the previous
    action_velocity: bool = False


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Two-stage training (paper: Adam 1e-4, 600 epochs) and the held-out split."""

    epochs: int = 600  # both stages together
    stage1_epochs: int = 200  # force + contact from all object bits and `stage1_action_bits`
    stage1_action_bits: int = 2  # action bits the first stage may use
    lr: float = 1e-4  # Adam learning rate
    batch_size: int = 64  # interactions per step
    test_size: int = 1000  # held out, stratified by object
    val_fraction: float = 0.1  # of the rest, for the `best` checkpoint
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # networks trained side by side under vmap
    split_seed: int = 0  # of the held-out / validation split (the same for every seed)
    checkpoint_every: int = 25  # epochs between `last` checkpoints (and NaN checks)
    variants: tuple[str, ...] = ("ours", "single_stage", "fully_connected")  # Table I rows
    epoch_mode: str = "auto"  # scan (one lax.scan per epoch) | loop (jitted steps) | auto
    # weight of the code-usage entropy of both bottlenecks subtracted from the loss (0: the
    # paper's loss alone); symjax.train.losses.code_usage_entropy
    usage_weight: float = 0.0
    usage_stage2: float = 1.0  # the usage weight's multiplier in stage 2 (0: stage 1 only)
    # stage 1 trains the object encoder too (the paper); False: the object encoder learns from
    # stage 2 on, from every effect channel, and stage 1 shapes the action codes alone
    stage1_objects: bool = True
    # weight of the force and contact channels against the position channels in stage 2's loss
    # (1: the paper's Eq. 4, every channel alike)
    stage2_force_weight: float = 1.0
    # stop once no seed's stage-2 validation loss improved for this many epochs (0: never); the
    # best-validation parameters are the result either way
    patience: int = 0


@dataclasses.dataclass(frozen=True)
class CnmpConfig:
    """Symbol-conditioned CNMP controller (Seker et al., RSS 2019): gamma = [z_a, z_o, p_0]."""

    encoder_hidden: tuple[int, ...] = (128, 128, 128)  # CNMP encoder's hidden widths
    decoder_hidden: tuple[int, ...] = (128, 128, 128)  # CNMP decoder's hidden widths
    min_std: float = 0.01  # on standardised joint angles
    max_context: int = 1  # observations per sample (the first at t = 0): uniform on 1..max_context;
    # 1 trains exactly the inference condition (only the shared start pose is known)
    n_targets: int = 8  # query points per sample and step
    lr: float = 1e-3  # Adam(W) learning rate
    weight_decay: float = 0.0  # AdamW's decoupled decay (0: Adam)
    epochs: int = 300  # passes over the training interactions (imagined ones included)
    batch_size: int = 64  # trajectories per step
    # imagined demonstrations per seen object: exploration trajectories drawn as the collection
    # draws them but never executed, labelled with the trained action encoder's symbols
    # (train/imagined.py); 0: the recorded interactions alone, as the paper
    imagined: int = 0
    seed: int = 0  # of the initialisation and the context/target draws
    checkpoint_every: int = 50  # epochs between checkpoints


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Effect library and A* over it (the paper's d_max = 4)."""

    d_max: int = 4  # longest plan (actions)
    epsilon: float = 0.02  # goal margin (m)
    action_cost: float = 0.02  # m-equivalent added per action, so shorter plans win ties
    max_expansions: int = 2000  # A* budget; the closest plan is returned when it runs out
    grid: float = 0.01  # closed-set cell (m), half the goal margin (5 mm: 72 % vs 99 % in budget)
    support_threshold: int = 3  # (z_o, z_a) pairs seen fewer times in training are not planned with
    min_t: int = 1  # shortest partial execution (control points)
    # where a plan may put the object (m): the workspace and 5 cm, so that every planned step
    # starts about where the controller has seen the object (the CNMP is conditioned on it)
    bounds_x: tuple[float, float] = (0.35, 0.95)
    bounds_y: tuple[float, float] = (-0.35, 0.35)
    drift_delta: float = 0.03  # replan when the object is this far from the library's prediction
    tests_per_object: int = 100  # per task and run
    runs: int = 3  # independent test sets (seeds) per object and task
    task_objects: tuple[str, ...] = ("ball", "cube", "block_x", "block_y", "block_z")  # Table II
    novel_objects: tuple[str, ...] = NOVEL_OBJECTS  # few-shot categorisation, Table III
    fewshot_demos: int = 3  # random exploration interactions per novel object (paper: 3)
    # the demonstrations take push, pick-X, pick-Y in turn (False: each drawn, as in exploration)
    fewshot_cover: bool = True
    # effect matching's score: "nll" (the demonstrations' likelihood under each symbol's decoded
    # mean and residual spread) or "mse" (distance to the decoded mean alone)
    fewshot_rule: str = "nll"
    # m of step cost per m of an action's spread (the RMS distance of its recorded position
    # effects from the decoded ones, for the planned object symbol): A* prefers the actions the
    # library predicts well. 0: the paper's cost (an agent without a spread plans with 0)
    risk_weight: float = 0.0


@dataclasses.dataclass(frozen=True)
class CeilingConfig:
    """The simulator planner (act.ceiling): the ceiling of the primitives themselves, found by
    greedy predictive sampling with the physics as the model, on the first `tests` seeded tests
    of each task and object (run 0's, of plan.tests_per_object)."""

    tests: int = 5  # first tests per object and task (plan.tests_per_object where fewer)
    # directions (rad) around the bearing from the object to its goal, per primitive
    aim: tuple[float, ...] = (0.0, -0.1, 0.1, -0.25, 0.25)
    n_dir: int = 0  # more directions on a uniform grid (turned at random each step)
    lifts: tuple[float, ...] = (0.14,)  # carry heights of the pick-and-places tried (m)
    keep: int = 4  # screened candidates per test re-run as partial executions (exact outcome)
    tolerance: float = 0.005  # Task 1 stops once the object is this close to its goal (m)
    seed: int = 0  # of the grid's turns


@dataclasses.dataclass(frozen=True)
class DiffusionConfig:
    """Diffusion Policy baseline (Chi et al., RSS 2023); defaults = the reference's hybrid image
    policy (train_diffusion_unet_hybrid_workspace.yaml: ResNet-18 with GroupNorm and spatial
    softmax, To = 2, H = 16, 8 actions executed, DDPM x 100) except the schedule length, the
    crop (of a 64 px depth image), the stem pool and the U-Net widths (the paper preset's)."""

    # image: the hybrid policy (depth image + low-dim state); lowdim: the reference's low-dim
    # policy (object positions, joint commands and goal alone; no image encoder)
    obs: str = "image"
    # receding horizon: observe n_obs_steps control points, predict horizon, execute n_action_steps
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    down_dims: tuple[int, ...] = (512, 1024, 2048)  # ConditionalUnet1D widths
    step_embed_dim: int = 128  # diffusion-step embedding
    kernel_size: int = 5  # U-Net temporal convolution width
    n_groups: int = 8  # GroupNorm groups of the U-Net
    resnet_widths: tuple[int, ...] = (64, 128, 256, 512)  # ResNet-18 stages
    resnet_blocks: tuple[int, ...] = (2, 2, 2, 2)  # basic blocks per stage
    stem_pool: bool = False  # the stem's max pool (the reference's; see symjax.models.resnet)
    num_keypoints: int = 32  # spatial-softmax keypoints (x, y each)
    image_embed_dim: int = 64  # the linear layer after the keypoints
    crop_size: int = 58  # random crop in training (90 % of the 64 px side), centre crop at test
    train_steps: int = 100  # DDPM steps, squaredcos_cap_v2 betas, epsilon prediction
    sampler: str = "ddpm"  # ddpm | ddim
    inference_steps: int = 100  # denoising steps per sample
    clip_sample: bool = True  # clip the predicted x_0 to [-1, 1] at every denoising step
    lr: float = 1e-4  # AdamW learning rate
    betas: tuple[float, float] = (0.95, 0.999)  # AdamW's moment decays
    weight_decay: float = 1e-6  # AdamW's decoupled decay
    warmup_steps: int = 500  # linear warm-up steps, then cosine decay to 0 over the run
    ema_power: float = 0.75  # EMA decay 1 - (1 + step)^-power, capped at ema_max
    ema_max: float = 0.9999  # the EMA decay's cap
    batch_size: int = 64  # windows per step
    # an epoch (one metrics.jsonl line, the checkpoint unit) is steps_per_epoch optimisation
    # steps on windows drawn without replacement
    epochs: int = 200  # epochs of the run
    steps_per_epoch: int = 0  # steps per epoch (0: one pass over all training windows)
    val_windows: int = 1024  # validation windows (one fixed draw) scored after every epoch
    seed: int = 0  # of the initialisation, windows and noise
    checkpoint_every: int = 25  # epochs between checkpoints
    max_executions: int = 4  # policy executions per test (the paper's d_max)
    execution_step: float = 0.2  # m of start-goal distance per execution (one primitive's reach)


@dataclasses.dataclass(frozen=True)
class Config:
    preset: str = "quick"  # the preset these values started from (debug | quick | paper)
    sim: SimConfig = SimConfig()
    collect: CollectConfig = CollectConfig()
    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()
    cnmp: CnmpConfig = CnmpConfig()
    plan: PlanConfig = PlanConfig()
    dp: DiffusionConfig = DiffusionConfig()
    ceiling: CeilingConfig = CeilingConfig()
    # JAX devices for mjx collection and training (1-D mesh, batches split over it); None = all
    # visible (every host's after jax.distributed.initialize()). The cpu backend ignores it.
    devices: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def _debug() -> Config:
    return Config(
        preset="debug",
        collect=CollectConfig(objects=("cube", "block_x"), per_object=8, batch=8, shard_size=4),
        model=ModelConfig(
            cnn_channels=(4, 8),
            d_model=16,
            n_heads=2,
            n_layers=1,
            fc_hidden=(32,),
            decoder_hidden=(32,),
        ),
        train=TrainConfig(
            epochs=2, stage1_epochs=1, batch_size=4, test_size=4, seeds=(0, 1), checkpoint_every=1
        ),
        cnmp=CnmpConfig(
            encoder_hidden=(16,), decoder_hidden=(16,), epochs=2, batch_size=4, checkpoint_every=1
        ),
        plan=PlanConfig(
            max_expansions=500,
            tests_per_object=2,
            runs=1,
            task_objects=("cube",),
            novel_objects=("torus",),
        ),
        ceiling=CeilingConfig(tests=1, n_dir=2, aim=(0.0,), lifts=(0.14,), keep=2),
        dp=DiffusionConfig(
            down_dims=(16, 32),
            step_embed_dim=16,
            kernel_size=3,
            resnet_widths=(4, 8),
            resnet_blocks=(1, 1),
            num_keypoints=4,
            image_embed_dim=8,
            sampler="ddim",
            inference_steps=4,
            warmup_steps=2,
            batch_size=4,
            epochs=2,
            steps_per_epoch=3,
            val_windows=8,
            checkpoint_every=1,
        ),
    )


def _quick() -> Config:
    return Config(
        preset="quick",
        # a smaller network than the paper's, so that a 2-core CPU can give it enough steps
        model=ModelConfig(cnn_channels=(8, 16, 32, 32), d_model=32, n_heads=2),
        train=TrainConfig(
            epochs=250,
            stage1_epochs=30,
            lr=1e-3,
            batch_size=32,
            test_size=200,
            seeds=(0,),
            checkpoint_every=50,
            usage_weight=0.3,
        ),
        # a fifth of the paper's interactions: 1000 imagined demonstrations per object give the
        # CNMP starts all over the workspace for every symbol (train/imagined.py)
        cnmp=CnmpConfig(epochs=100, checkpoint_every=50, imagined=1000),
        # A* weighs each action's spread: plans favour the action codes the library predicts well
        plan=PlanConfig(tests_per_object=100, runs=1, max_expansions=1000, risk_weight=1.0),
        # 0.85M parameters, ~70 ms per step at batch 32 on a 2-core CPU: the U-Net's width buys
        # more per step than the image encoder's (a (16, 32, 64) U-Net behind a 4-stage trunk,
        # same step time: validation loss 0.29 against 0.07 after 1000 steps)
        dp=DiffusionConfig(
            down_dims=(32, 64, 128),
            step_embed_dim=32,
            kernel_size=3,
            resnet_widths=(8, 16, 32),
            resnet_blocks=(1, 1, 1),
            stem_pool=True,  # 58 px -> 29 -> 15 -> 15 -> 8 -> 4: a 4x4 keypoint map
            sampler="ddim",
            inference_steps=8,
            lr=1e-3,  # few steps on a CPU: 10x the reference rate, as train.lr in this preset
            warmup_steps=50,
            batch_size=32,
            epochs=20,
            steps_per_epoch=50,
            val_windows=256,
            checkpoint_every=10,
        ),
    )


def _paper() -> Config:
    return Config(
        preset="paper",
        collect=CollectConfig(per_object=1000, batch=1000, shard_size=1000),
        # the paper gives no batch size; 128 as in our runs. The code-usage term works against
        # collapsed bottlenecks; early stopping ends training once no seed's validation improves
        train=TrainConfig(batch_size=128, usage_weight=0.3, patience=100),
        # a GPU batch holds many more candidates: a finer fan, a grid around it, three lifts
        ceiling=CeilingConfig(
            tests=20,
            aim=(0.0, -0.05, 0.05, -0.1, 0.1, -0.2, 0.2, -0.35, 0.35),
            n_dir=8,
            lifts=(0.08, 0.14, 0.20),
            keep=8,
        ),
        # ResNet-18 (11.2M) and a (256, 512, 1024) U-Net (64.2M): 257 GFLOP and 33 GB of HLO
        # traffic per step at batch 64 (XLA's cost analysis); at the 30 TFLOP/s and 2 TB/s an
        # H100 reached on an earlier 250M-parameter horizon-50 U-Net of this baseline (1358
        # GFLOP, 45 ms a step), 9-16 ms a step: 15k steps (5 passes over the 180k training
        # windows) in 2.5-4 min. DDIM x 16: 7 samples per execution
        dp=DiffusionConfig(
            down_dims=(256, 512, 1024),
            sampler="ddim",
            inference_steps=16,
            epochs=30,
            steps_per_epoch=500,
            val_windows=2048,
            checkpoint_every=10,
        ),
    )


PRESETS = {"debug": _debug, "quick": _quick, "paper": _paper}


def get_config(preset: str) -> Config:
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
    return PRESETS[preset]()


def from_dict(d: dict[str, Any]) -> Config:
    """Inverse of Config.to_dict (lists become tuples)."""

    def build(cls, values):
        kwargs = {}
        for f in dataclasses.fields(cls):
            if f.name not in values:
                continue
            v = values[f.name]
            if dataclasses.is_dataclass(f.default):
                v = build(type(f.default), v)
            elif isinstance(v, list):
                v = tuple(v)
            kwargs[f.name] = v
        return cls(**kwargs)

    return build(Config, d)


def with_defaults(sections: dict[str, Any]) -> dict[str, Any]:
    """Config sections as an older run recorded them ({"dp": {...}, ...}, Config.to_dict's), with
    the fields added since at their defaults (a new field's default keeps the old behaviour), so
    that they compare equal to the same settings recorded now."""
    full = from_dict(sections).to_dict()
    return {k: full[k] if isinstance(v, dict) and k in full else v for k, v in sections.items()}


def differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted paths of the fields where two config dicts (`Config.to_dict`) differ, sorted."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b, path = old.get(key), new.get(key), f"{prefix}{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, path + ".")
        elif a != b:
            out.append(path)
    return out
