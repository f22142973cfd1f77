"""Videos of executed plans: C MuJoCo replays each step, mujoco.Renderer draws it headless."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image, ImageDraw

from symjax.act.run_tasks import object_symbol, outcome, run_task
from symjax.gl import GL_BACKENDS as GL_BACKENDS
from symjax.gl import gl_available, no_gl_notice
from symjax.sim.backends import expand_ctrl
from symjax.sim.objects import resolve_object
from symjax.sim.scene import build_scene

# a free camera that shows the arm, its base and the planning area of the table (no MJCF change)
CAMERA = {"lookat": (0.5, 0.0, 0.32), "azimuth": 120.0, "elevation": -30.0, "distance": 1.9}


def replay(scene, qpos0: np.ndarray, ctrl: np.ndarray, n_sub: int, stride: int = 1) -> np.ndarray:
    """One executed step again in C MuJoCo, as CpuEngine runs it: qpos0 [nq], control points
    ctrl [P, 7] -> qpos [F, nq] at control points 0 (the start), stride, 2 stride, ... and P."""
    m = scene.m
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.qpos[:] = qpos0
    u = expand_ctrl(np.asarray(ctrl, np.float64), n_sub)
    n_points = len(ctrl)
    keep = set(range(stride, n_points + 1, stride)) | {n_points}
    out = [d.qpos.copy()]
    for k, uk in enumerate(u):
        d.ctrl[:] = uk
        mujoco.mj_step(m, d)
        if (k + 1) % n_sub == 0 and (k + 1) // n_sub in keep:
            out.append(d.qpos.copy())
    return np.stack(out)


def _marker(scn, pos, radius: float = 0.02, rgba=(0.1, 0.9, 0.2, 0.5)) -> None:
    if scn.ngeom < scn.maxgeom:
        mujoco.mjv_initGeom(
            scn.geoms[scn.ngeom],
            mujoco.mjtGeom.mjGEOM_SPHERE,
            np.array([radius, 0, 0], np.float64),
            np.asarray(pos, np.float64),
            np.eye(3).ravel(),
            np.asarray(rgba, np.float32),
        )
        scn.ngeom += 1


def _caption(img: np.ndarray, text: str, bottom: str | None = None, ok: bool | None = None):
    """The frame with `text` on a black band at the top and `bottom` (the outcome) on one at the
    bottom, green when ok, red when not, white when not said."""
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    draw.rectangle((0, 0, im.width, 14), fill=(0, 0, 0))
    draw.text((4, 2), text, fill=(255, 255, 255))
    if bottom:
        colour = {True: (90, 255, 90), False: (255, 110, 110), None: (255, 255, 255)}[ok]
        draw.rectangle((0, im.height - 15, im.width, im.height), fill=(0, 0, 0))
        draw.text((4, im.height - 13), bottom, fill=colour)
    return im


def write_video(frames: list, path: Path, fps: float) -> None:
    """PIL images -> .gif (Pillow) or .mp4 (ffmpeg on PATH, else an error that says so)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        frames[0].save(
            path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0
        )
        return
    if path.suffix != ".mp4":
        raise ValueError(f"video format {path.suffix!r}: choose .gif or .mp4")
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise ValueError("no MP4 encoder: ffmpeg is not on PATH (write a .gif instead)")
    w, h = frames[0].size
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
    cmd += ["-s", f"{w}x{h}", "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p", str(path)]
    data = b"".join(np.asarray(f.convert("RGB")).tobytes() for f in frames)
    subprocess.run(cmd, input=data, check=True)


def render_episode(
    scene,
    qpos0_per_step: list,
    ctrl_per_step: list,
    path: str | Path,
    *,
    n_sub: int,
    fps: float = 10.0,
    size: tuple[int, int] = (240, 320),
    stride: int = 2,
    titles: list[str] | None = None,
    goal: np.ndarray | None = None,
    outcome: str | None = None,
    ok: bool | None = None,
    hold: float = 1.5,
) -> Path:
    """Replay every executed step (qpos0 [nq] and ctrl [P, 7] each, as Episode.start_qpos and
    Episode.ctrls hold them) and write its frames, every `stride` control points, one caption per
    step, `goal` [3] as a green sphere, to path (.gif or .mp4). size = (height, width).
    outcome: a caption at the bottom of the last step's frames (green if ok, red if not), whose
    last frame is then held for `hold` seconds."""
    if gl_available() is None:
        raise RuntimeError(no_gl_notice())
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = CAMERA["lookat"]
    cam.azimuth, cam.elevation, cam.distance = (
        CAMERA["azimuth"],
        CAMERA["elevation"],
        CAMERA["distance"],
    )
    m = scene.m
    d = mujoco.MjData(m)
    frames = []
    with mujoco.Renderer(m, *size) as renderer:
        for k, (q0, ctrl) in enumerate(zip(qpos0_per_step, ctrl_per_step, strict=True)):
            text = titles[k] if titles else f"step {k + 1}/{len(ctrl_per_step)}"
            last = outcome if k == len(ctrl_per_step) - 1 else None
            for q in replay(scene, q0, ctrl, n_sub, stride):
                d.qpos[:] = q
                mujoco.mj_forward(m, d)
                renderer.update_scene(d, cam)
                if goal is not None:
                    _marker(renderer.scene, goal)
                frames.append(_caption(renderer.render(), text, last, ok))
    if outcome and frames:
        frames += [frames[-1]] * round(hold * fps)
    path = Path(path)
    write_video(frames, path, fps)
    return path


def render_videos(
    cfg, agent, objects, tasks, k: int, out_dir: str | Path, seed: int = 0, report=None, **video
) -> list[Path]:
    """k seeded tests of every task on every object, each replayed into
    out_dir/videos/<object>_task<task>_<i>.gif with its outcome (run_tasks.outcome) captioned on
    the last step. report(path, success, outcome line), if given, is called after each video.
    Without OpenGL: prints one notice, returns []."""
    if gl_available() is None:
        print(no_gl_notice())
        return []
    paths = []
    for obj in objects:
        name = resolve_object(obj).name
        z_o = object_symbol(agent.trained, obj, cfg, agent.seed_index)
        for task in tasks:
            res = run_task(
                cfg, task, obj, z_o, agent.library, agent.controller, k, seed, cfg.collect.backend
            )
            for i, ep in enumerate(res["episodes"]):
                tests = res["tests"]
                h = None if task == 1 else float(tests.target_height[i])
                scene = build_scene(obj, h)
                head = f"{name} task {task} #{i}"
                named = agent.action_primitives
                titles = [
                    f"{head}  step {s + 1}/{len(ep.executed)}: z_a={za}"
                    + (f" {named[za]}" if za in named else "")
                    + f" t={t}"
                    for s, (za, t) in enumerate(ep.executed)
                ]
                starts, ctrls = ep.start_qpos, ep.ctrls
                if not ctrls:  # nothing executed: one still frame of the start, saying why
                    xy = None if h is None else tests.target_xy[i]
                    starts, ctrls = [scene.home_qpos(tests.start[i], xy)], [np.zeros((0, 7))]
                    titles = [f"{head}  {ep.plan.message}"]
                path = Path(out_dir) / "videos" / f"{name}_task{task}_{i}.gif"
                ok, caption = outcome(cfg, res, i, short=True)
                paths.append(
                    render_episode(
                        scene,
                        starts,
                        ctrls,
                        path,
                        n_sub=cfg.sim.n_sub,
                        titles=titles,
                        goal=ep.goal,
                        outcome=caption,
                        ok=ok,
                        **video,
                    )
                )
                if report is not None:
                    report(paths[-1], *outcome(cfg, res, i))
    return paths
