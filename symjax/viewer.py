"""`symjax view`: a planned test replayed in MuJoCo's interactive viewer (a display is needed;
without one, `symjax render` films the same test headless).

The viewer shows the qpos trajectory C MuJoCo gives when it runs every executed step again
from the state the step started in (`render.replay`, as the cpu engine runs it), in real time,
with the goal as a green sphere, over and over until the window is closed.
"""

from __future__ import annotations

import os
import sys
import time

import mujoco
import numpy as np

from symjax.render import _marker, replay


class ViewerError(ValueError):
    """No interactive viewer can open here (no display, or a headless OpenGL chosen)."""


def display_problem() -> str | None:
    """Why MuJoCo's interactive viewer cannot open in this process; None when it can. The
    viewer draws through GLFW on a display: Linux needs DISPLAY (X11) or WAYLAND_DISPLAY, and
    MUJOCO_GL must not name a headless backend."""
    gl = os.environ.get("MUJOCO_GL", "").lower().strip()
    if gl in ("egl", "osmesa"):
        return f"MUJOCO_GL={gl} is headless OpenGL"
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    try:
        import glfw  # lazy: a display library, optional (display_problem says when it is missing)
    except Exception as exc:  # the library or its shared object is missing
        return f"GLFW is unavailable ({type(exc).__name__}: {exc})"
    if not glfw.init():
        return "GLFW cannot open the display"
    return None


def trajectory(scene, starts: list, ctrls: list, n_sub: int) -> np.ndarray:
    """qpos [F, nq] of every executed step again (start qpos [nq] and ctrl [P, 7] each, as
    Episode.start_qpos and Episode.ctrls hold them), at every control point, steps one after
    the other (each from its own start: the arm back at home between steps)."""
    if not ctrls:
        return np.asarray(starts, np.float64).reshape(len(starts), -1)
    return np.concatenate(
        [replay(scene, q0, ctrl, n_sub, 1) for q0, ctrl in zip(starts, ctrls, strict=True)]
    )


def view(scene, qpos: np.ndarray, dt: float, goal: np.ndarray | None = None) -> None:
    """Play qpos [F, nq] in the passive viewer, one frame every dt seconds, looping (a second's
    pause between loops) until the window is closed."""
    # lazy: mujoco.viewer imports GLFW, a display library that may be missing (display_problem)
    from mujoco import viewer as mujoco_viewer

    m = scene.m
    d = mujoco.MjData(m)
    with mujoco_viewer.launch_passive(m, d) as v:
        if goal is not None:
            with v.lock():
                v.user_scn.ngeom = 0
                _marker(v.user_scn, goal)
        while v.is_running():
            for q in qpos:
                t0 = time.perf_counter()
                with v.lock():
                    d.qpos[:] = q
                    mujoco.mj_forward(m, d)
                v.sync()
                if not v.is_running():
                    return
                time.sleep(max(0.0, dt - (time.perf_counter() - t0)))
            time.sleep(1.0)
