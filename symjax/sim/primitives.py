"""The paper's exploration primitives (push, pick-and-place X/Y-aligned) as tool paths ->
ctrl [T, 7].

Pure JAX, one scene at a time: vmap over interactions at the call site.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from symjax.sim.kinematics import tcp_pose, track_ik
from symjax.sim.scene import GRIPPER_CLOSED, GRIPPER_OPEN, Q_HOME

PUSH, PICK_X, PICK_Y = 0, 1, 2
PRIMITIVES = ("push", "pick_place_x", "pick_place_y")
# the tool paths' version, recorded in every dataset's manifest: a dataset of other paths is
# never resumed as if it were this one's (2: pushes pass over the object and back off first)
VERSION = 2
N_PARAMS = 4  # params[K]: direction (rad), lift height (m), tool yaw (rad), max IK residual (m)
PUSH_HEIGHT = 0.055  # TCP height while pushing: pad bottoms 1 cm above the table
TALL = 0.10  # objects taller than this (m) are pushed with the pads 1 cm higher
TALL_PUSH_HEIGHT = 0.065
CLEARANCE = 0.10  # the tool moves over an object this far above its top (m)
RETREAT = 0.03  # after a push the tool backs off this far before it lifts (m)
PAD_HALF = 0.02  # half-size of the closed pads along the push direction
SAFE_HEIGHT = 0.25
# keyframes on a 0..1 clock (x (T - 1) control points); both primitives have 11 so they stack
_PUSH_CLOCK = jnp.array([0, 2, 10, 16, 26, 36, 39, 42, 45, 47, 49]) / 49
_PICK_CLOCK = jnp.array([0, 2, 10, 14, 19, 23, 29, 39, 42, 47, 49]) / 49
_PUSH_GRIP = (jnp.array([0, 2, 6, 49]) / 49, jnp.array([GRIPPER_OPEN, GRIPPER_OPEN, 0.0, 0.0]))
_PICK_GRIP = (
    jnp.array([0, 19, 23, 39, 42, 49]) / 49,
    jnp.array(
        [GRIPPER_OPEN, GRIPPER_OPEN, GRIPPER_CLOSED, GRIPPER_CLOSED, GRIPPER_OPEN, GRIPPER_OPEN]
    ),
)


def smooth_interp(clock: jax.Array, times: jax.Array, values: jax.Array) -> jax.Array:
    """Piecewise interpolation with a smoothstep in each segment. clock [T], times [K],
    values [K, ...]."""
    idx = jnp.clip(jnp.searchsorted(times, clock, side="right") - 1, 0, times.shape[0] - 2)
    t0, t1 = times[idx], times[idx + 1]
    f = jnp.clip((clock - t0) / jnp.maximum(t1 - t0, 1e-9), 0.0, 1.0)
    s = f * f * (3.0 - 2.0 * f)
    s = s.reshape(s.shape + (1,) * (values.ndim - 1))
    return values[idx] * (1.0 - s) + values[idx + 1] * s


def wrap_half_pi(angle: jax.Array) -> jax.Array:
    """The pads are symmetric under a half turn: bring a yaw into [-pi/2, pi/2)."""
    return (angle + jnp.pi / 2) % jnp.pi - jnp.pi / 2


def push_keyframes(p: jax.Array, half: jax.Array, direction: jax.Array, distance: float):
    """Tool keyframes [11, 3] and yaw [11] that push the object `distance` along `direction`."""
    home, _ = tcp_pose(jnp.array(Q_HOME))
    u = jnp.array([jnp.cos(direction), jnp.sin(direction), 0.0])
    reach = jnp.abs(u[0]) * half[0] + jnp.abs(u[1]) * half[1] + PAD_HALF  # TCP-to-centre at contact
    start = p + (-(reach + 0.04)) * u
    end = p + (distance - reach) * u
    # backing off before lifting and passing high over the object keep the pads from dragging
    # a tall object over on the way in or out
    back = end - RETREAT * u
    over = jnp.maximum(0.15, 2.0 * half[2] + CLEARANCE)
    h = jnp.where(2.0 * half[2] > TALL, TALL_PUSH_HEIGHT, PUSH_HEIGHT)
    z = lambda xy, height: jnp.array([xy[0], xy[1], height])  # noqa: E731
    mid = 0.5 * (start + end)
    pos = jnp.stack(
        [
            home,
            home,
            z(start, over),
            z(start, h),
            z(mid, h),
            z(end, h),
            z(back, h),
            z(back, over),
            z(back, SAFE_HEIGHT),
            z(back, SAFE_HEIGHT),
            z(back, SAFE_HEIGHT),
        ]
    )
    yaw = wrap_half_pi(direction)  # pad face (tool x) along the push direction
    yaws = jnp.array([0.0, 0.0] + [1.0] * 9) * yaw
    return pos, yaws


def pick_keyframes(p, half, direction, distance: float, lift, grasp_yaw):
    """Tool keyframes for grasp at the object, lift by `lift`, carry `distance` along `direction`,
    drop."""
    home, _ = tcp_pose(jnp.array(Q_HOME))
    u = jnp.array([jnp.cos(direction), jnp.sin(direction), 0.0])
    zg = jnp.maximum(
        0.05, 2.0 * half[2] - 0.04
    )  # pad centre 4 cm below the top, pads off the table
    at = lambda xy, h: jnp.array([xy[0], xy[1], h])  # noqa: E731
    goal = p + distance * u
    pos = jnp.stack(
        [
            home,
            home,
            at(p - 0.08 * u, zg + 0.12),
            at(p, zg + 0.08),
            at(p, zg),
            at(p, zg),
            at(p, zg + lift),
            at(goal, zg + lift),
            at(goal, zg + lift),
            at(goal, SAFE_HEIGHT + 0.05),
            at(goal, SAFE_HEIGHT + 0.05),
        ]
    )
    yaws = jnp.array([0.0, 0.0] + [1.0] * 9) * grasp_yaw
    return pos, yaws


def primitive_ctrl(
    key: jax.Array,
    obj_pos: jax.Array,
    half_extent: jax.Array,
    primitive: jax.Array,
    T: int,
    distance: float = 0.20,
    lift_range: tuple[float, float] = (0.05, 0.20),
    ik_iters: int = 30,
) -> tuple[jax.Array, jax.Array]:
    """One random exploration interaction: direction uniform on [0, 2 pi), lift height uniform on
    lift_range, then `primitive_trajectory`. Returns ctrl [T, 7] and params [N_PARAMS]."""
    k_dir, k_lift = jax.random.split(key)
    direction = jax.random.uniform(k_dir, (), minval=0.0, maxval=2 * jnp.pi)
    lift = jax.random.uniform(k_lift, (), minval=lift_range[0], maxval=lift_range[1])
    return primitive_trajectory(
        obj_pos, half_extent, primitive, direction, lift, T, distance, ik_iters
    )


def primitive_trajectory(
    obj_pos: jax.Array,
    half_extent: jax.Array,
    primitive: jax.Array,
    direction: jax.Array,
    lift: jax.Array,
    T: int,
    distance: float = 0.20,
    ik_iters: int = 30,
) -> tuple[jax.Array, jax.Array]:
    """The joint trajectory of one primitive. obj_pos [3] (resting), half_extent [3] (world, m),
    primitive in {PUSH, PICK_X, PICK_Y}, direction (rad) of the push / carry, lift height (m).

    Returns ctrl [T, 7] (6 joint targets rad, gripper half-opening m) and params [N_PARAMS].
    """
    grasp_yaw = jnp.where(primitive == PICK_Y, jnp.pi / 2, 0.0)
    push_pos, push_yaw = push_keyframes(obj_pos, half_extent, direction, distance)
    pick_pos, pick_yaw = pick_keyframes(obj_pos, half_extent, direction, distance, lift, grasp_yaw)
    is_push = primitive == PUSH
    clock = jnp.linspace(0.0, 1.0, T)
    pos = jnp.where(
        is_push,
        smooth_interp(clock, _PUSH_CLOCK, push_pos),
        smooth_interp(clock, _PICK_CLOCK, pick_pos),
    )
    yaw = jnp.where(
        is_push,
        smooth_interp(clock, _PUSH_CLOCK, push_yaw),
        smooth_interp(clock, _PICK_CLOCK, pick_yaw),
    )
    grip = jnp.where(is_push, smooth_interp(clock, *_PUSH_GRIP), smooth_interp(clock, *_PICK_GRIP))
    q, residual = track_ik(jnp.array(Q_HOME), pos, yaw, iters=ik_iters)
    ctrl = jnp.concatenate([q, grip[:, None]], axis=1)
    tool_yaw = jnp.where(is_push, wrap_half_pi(direction), grasp_yaw)
    params = jnp.stack([direction, jnp.where(is_push, 0.0, lift), tool_yaw, residual.max()])
    return ctrl, params


def epilogue_ctrl(q_last: jax.Array, n: int, lift: float = 0.15, ik_iters: int = 30) -> jax.Array:
    """Partial-execution epilogue after a truncated action: open the gripper, lift the tool
    straight up by `lift`, hold (the object settles). q_last [7] (last ctrl row) -> ctrl [n, 7]."""
    pos0, rot0 = tcp_pose(q_last[:6])
    yaw = jnp.arctan2(-rot0[0, 1], rot0[1, 1])  # tool y axis = (-sin yaw, cos yaw, 0)
    clock = jnp.linspace(0.0, 1.0, n)
    times = jnp.array([0.0, 0.25, 0.7, 1.0])
    pos = smooth_interp(
        clock,
        times,
        jnp.stack([pos0, pos0, pos0 + jnp.array([0, 0, lift]), pos0 + jnp.array([0, 0, lift])]),
    )
    q, _ = track_ik(q_last[:6], pos, jnp.full((n,), yaw), iters=ik_iters)
    grip = smooth_interp(clock, times[:2], jnp.array([q_last[6], GRIPPER_OPEN]))
    return jnp.concatenate([q, grip[:, None]], axis=1)


def partial_execution(
    ctrl: jax.Array, t: jax.Array, n_epilogue: int, ik_iters: int = 30
) -> jax.Array:
    """The partial execution of a planned (z_a, t): ctrl [T, 7] up to control point t
    (1 <= t <= T, may be traced), then the epilogue, then holding. -> [T + n_epilogue, 7]."""
    T = ctrl.shape[0]
    t = jnp.clip(t, 1, T)
    epi = epilogue_ctrl(ctrl[t - 1], n_epilogue, ik_iters=ik_iters)
    k = jnp.arange(T + n_epilogue)
    from_epi = epi[jnp.clip(k - t, 0, n_epilogue - 1)]
    return jnp.where((k < t)[:, None], ctrl[jnp.minimum(k, T - 1)], from_epi)
