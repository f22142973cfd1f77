"""Scene assembly with MjSpec (robot + table + one object [+ stacking target]); name -> id
lookups once."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from pathlib import Path

import mujoco
import numpy as np

from symjax.sim.objects import MJCF_DIR, ObjectSpec, load_object_spec, resolve_object

GRIPPER_OPEN = 0.055  # finger joint target (m): inner pad faces 11 cm apart
GRIPPER_CLOSED = 0.0
# Elbow-up, tool-down configuration with the TCP at (0.65, 0, 0.35), yaw 0 (found by solve_ik).
Q_HOME = (2.8704, -1.5986, 2.0120, -1.9842, -1.5708, 1.2996)
# the control vector [7] of the home pose: arm at Q_HOME, gripper open; every demonstration and
# every executed step starts here
HOME_CTRL = np.array(Q_HOME + (GRIPPER_OPEN,), np.float32)
OBJECT_GROUP, TABLE_GROUP = 0, 1  # geom groups the depth camera sees


class SceneError(ValueError):
    """A scene that cannot be built or put on MJX; the message says why."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """A compiled world for one object. Indices are resolved once here, never inside jit."""

    obj: ObjectSpec
    m: mujoco.MjModel
    obj_qpos: int  # address of the object's free joint in qpos (7: pos, quat)
    obj_qvel: int
    rest_z: float  # height of the object's body origin when it rests on the table
    half_extent: np.ndarray  # [3] world half-size of the object at rest (AABB), m
    sensors: dict  # name -> (adr, dim) in sensordata
    target_qpos: int | None = None
    target_height: float | None = None

    @property
    def name(self) -> str:
        return self.obj.name

    @property
    def nu(self) -> int:
        return self.m.nu

    def sensor(self, sensordata: np.ndarray, name: str) -> np.ndarray:
        """Slice one named sensor out of [..., nsensordata]."""
        adr, dim = self.sensors[name]
        return sensordata[..., adr : adr + dim]

    def home_qpos(self, obj_pos: np.ndarray | None = None, target_pos=None) -> np.ndarray:
        """qpos [nq]: arm at home, gripper open, object resting at obj_pos ([2] xy or [3])."""
        qpos = np.array(self.m.qpos0, dtype=np.float64)
        qpos[:6] = Q_HOME
        qpos[6:8] = GRIPPER_OPEN
        if obj_pos is not None:
            qpos[self.obj_qpos : self.obj_qpos + 3] = self.rest_position(obj_pos)
            qpos[self.obj_qpos + 3 : self.obj_qpos + 7] = self.obj.quat
        if target_pos is not None and self.target_qpos is not None:
            qpos[self.target_qpos : self.target_qpos + 2] = np.asarray(target_pos)[:2]
            qpos[self.target_qpos + 2] = self.target_height / 2
            qpos[self.target_qpos + 3 : self.target_qpos + 7] = (1, 0, 0, 0)
        return qpos

    def rest_position(self, obj_pos) -> np.ndarray:
        obj_pos = np.asarray(obj_pos, dtype=np.float64)
        z = self.rest_z if obj_pos.shape[-1] == 2 else obj_pos[2]
        return np.array([obj_pos[0], obj_pos[1], z])


def _attach(spec: mujoco.MjSpec, child: mujoco.MjSpec, prefix: str) -> str:
    body = list(child.worldbody.bodies)[0]
    name = body.name
    frame = spec.worldbody.add_frame()
    spec.attach(child, prefix=prefix, frame=frame)
    return prefix + name


def _rest_geometry(m: mujoco.MjModel, body_id: int, qadr: int, quat) -> tuple[float, np.ndarray]:
    """Origin height and world half-extent of a body resting on z = 0 in orientation quat."""
    d = mujoco.MjData(m)
    d.qpos[qadr : qadr + 3] = 0.0
    d.qpos[qadr + 3 : qadr + 7] = quat
    mujoco.mj_kinematics(m, d)
    corners = []
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for g in np.nonzero(m.geom_bodyid == body_id)[0]:
        centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        local = centre + signs * half
        corners.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
    pts = np.concatenate(corners)
    lo, hi = pts.min(0), pts.max(0)
    return float(-lo[2]), (hi - lo) / 2


@functools.lru_cache(maxsize=32)
def build_scene(obj: str | ObjectSpec, target_height: float | None = None) -> Scene:
    """Robot + table + camera + the object (a catalogue name, a path, or an ObjectSpec).

    With target_height, a heavy stacking target block of that height (m) is added too.
    """
    spec_obj = obj if isinstance(obj, ObjectSpec) else resolve_object(obj)
    spec = mujoco.MjSpec.from_file(str(MJCF_DIR / "scene.xml"))
    body_name = _attach(spec, load_object_spec(spec_obj.path), "obj_")
    for sens, typ in (("object_pos", "FRAMEPOS"), ("object_quat", "FRAMEQUAT")):
        spec.add_sensor(
            name=sens,
            type=getattr(mujoco.mjtSensor, f"mjSENS_{typ}"),
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=body_name,
        )
    target_name = None
    if target_height is not None:
        if not 0.01 <= target_height <= 0.3:
            raise SceneError(f"target height {target_height} m is outside [0.01, 0.3]")
        target = mujoco.MjSpec.from_file(str(MJCF_DIR / "objects" / "target.xml"))
        target.geom("target_geom").size = [0.04, 0.04, target_height / 2]
        target_name = _attach(spec, target, "tgt_")
        spec.add_sensor(
            name="target_pos",
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=target_name,
        )
    try:
        m = spec.compile()
    except Exception as exc:
        raise SceneError(f"scene with object {spec_obj.name!r} does not compile: {exc}") from None
    for g in range(m.ngeom):  # the object's geoms are what the camera sees
        if m.geom_bodyid[g] == m.body(body_name).id:
            m.geom_group[g] = OBJECT_GROUP
    bid = m.body(body_name).id
    jnt = m.body_jntadr[bid]
    qadr, vadr = int(m.jnt_qposadr[jnt]), int(m.jnt_dofadr[jnt])
    rest_z, half = _rest_geometry(m, bid, qadr, spec_obj.quat)
    sensors = {
        m.sensor(i).name: (int(m.sensor_adr[i]), int(m.sensor_dim[i])) for i in range(m.nsensor)
    }
    target_qpos = None
    if target_name is not None:
        tj = m.body_jntadr[m.body(target_name).id]
        target_qpos = int(m.jnt_qposadr[tj])
    return Scene(spec_obj, m, qadr, vadr, rest_z, half, sensors, target_qpos, target_height)


def check_mjx(scene: Scene) -> None:
    """Raise SceneError (not a deep JAX traceback) when MJX cannot take this scene."""
    # lazy: mujoco.mjx imports JAX and MuJoCo Warp, whose absence (warp-lang is optional) it
    # reports on stdout at import
    from mujoco import mjx

    try:
        mjx.put_model(scene.m, impl="jax")
    except NotImplementedError as exc:
        raise SceneError(f"MJX cannot simulate object {scene.name!r}: {exc}") from None


def file_hashes(objects) -> dict[str, str]:
    """sha256 of every MJCF file the recordings of `objects` depend on (the world, the arm and
    each object's file), keyed by file name or object name: a dataset records them so that an
    edited file cannot be resumed into it."""

    def sha(path: Path) -> str:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()

    out = {f.name: sha(f) for f in sorted(MJCF_DIR.glob("*.xml"))}
    for o in objects:
        spec = o if isinstance(o, ObjectSpec) else resolve_object(o)
        out[f"object:{spec.name}"] = sha(spec.path)
    return out
