"""Headless OpenGL for mujoco.Renderer: the first backend (MUJOCO_GL, egl, osmesa) that renders
here, made the one this process renders with. No mujoco import at the top: mujoco reads
MUJOCO_GL once, at import, so a process that asks here first gets the backend set before it."""

from __future__ import annotations

import functools
import os
import subprocess
import sys

GL_BACKENDS = ("egl", "osmesa")
_PROBE = (
    "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); d = mujoco.MjData(m); "
    "mujoco.mj_forward(m, d); r = mujoco.Renderer(m, 8, 8); r.update_scene(d); r.render()"
)


def _candidates() -> tuple[str, ...]:
    user = os.environ.get("MUJOCO_GL", "").lower().strip()
    return tuple(dict.fromkeys(((user,) if user in GL_BACKENDS else ()) + GL_BACKENDS))


def no_gl_notice() -> str:
    return f"no OpenGL (tried {', '.join(_candidates())}): videos skipped"


def _probe(backend: str) -> bool:
    # mujoco reads MUJOCO_GL once, at import: each backend is tried in a fresh interpreter
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        return False
    return r.returncode == 0


def _activate(backend: str) -> bool:
    """Make mujoco.Renderer in this process open `backend` contexts."""
    if "mujoco" not in sys.modules:  # the documented way: set before mujoco is imported
        os.environ["MUJOCO_GL"] = backend
        return True
    from mujoco.rendering.classic import gl_context  # lazy: mujoco, once MUJOCO_GL is set

    current = getattr(gl_context, "GLContext", None)
    if current is not None and current.__module__.startswith(f"mujoco.{backend}"):
        return True
    if "OpenGL" in sys.modules and os.environ.get("PYOPENGL_PLATFORM", "") != backend:
        return False  # PyOpenGL has fixed another platform for this process
    # mujoco was imported with another MUJOCO_GL: swap the context class Renderer instantiates
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        else:
            from mujoco.osmesa import GLContext
    except (ImportError, OSError, AttributeError):
        return False
    os.environ["MUJOCO_GL"] = backend
    gl_context.GLContext = GLContext
    return True


@functools.lru_cache(maxsize=1)
def gl_available() -> str | None:
    """The first headless OpenGL backend (MUJOCO_GL if it names one, then egl, osmesa) that can
    render here, made the one this process renders with; None when none works."""
    for backend in _candidates():
        if _probe(backend) and _activate(backend):
            return backend
    return None
