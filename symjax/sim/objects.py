"""The object catalogue (seen, novel, stacking target) and the rules a user's object file must
meet."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from symjax.validate import MAX_OBJECT

MJCF_DIR = Path(__file__).resolve().parents[2] / "mjcf"
SEEN = ("ball", "cube", "block_x", "block_y", "block_z")
NOVEL = ("torus", "t_block", "cylinder", "u_block", "wide_block")
_H = math.sqrt(0.5)
# name -> (file under mjcf/objects, rest orientation quat w x y z). Block X/Y/Z are one block
# turned.
_CATALOGUE = {
    "ball": ("ball.xml", (1.0, 0.0, 0.0, 0.0)),
    "cube": ("cube.xml", (1.0, 0.0, 0.0, 0.0)),
    "block_x": ("block.xml", (1.0, 0.0, 0.0, 0.0)),
    "block_y": ("block.xml", (_H, 0.0, 0.0, _H)),
    "block_z": ("block.xml", (_H, 0.0, _H, 0.0)),
    "torus": ("torus.xml", (1.0, 0.0, 0.0, 0.0)),
    "t_block": ("t_block.xml", (1.0, 0.0, 0.0, 0.0)),
    "cylinder": ("cylinder.xml", (1.0, 0.0, 0.0, 0.0)),
    "u_block": ("u_block.xml", (1.0, 0.0, 0.0, 0.0)),
    "wide_block": ("wide_block.xml", (1.0, 0.0, 0.0, 0.0)),
}
# geom types that MJX collides against boxes (the table, the pads): no cylinder, no ellipsoid
_ALLOWED_GEOMS = {
    mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
    mujoco.mjtGeom.mjGEOM_BOX: "box",
    mujoco.mjtGeom.mjGEOM_MESH: "mesh",
}


class ObjectError(ValueError):
    """An object name or object file that symjax cannot use; the message says why."""


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """An object to put on the table: its name in outputs, its MJCF file and its rest
    orientation."""

    name: str
    path: Path
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    seen: bool = False


def known_objects() -> tuple[str, ...]:
    return SEEN + NOVEL


def resolve_object(name_or_path: str | Path) -> ObjectSpec:
    """A catalogue name (`cube`) or a path to a user MJCF file (`my/obj.xml`) -> ObjectSpec."""
    if isinstance(name_or_path, str) and name_or_path in _CATALOGUE:
        file, quat = _CATALOGUE[name_or_path]
        return ObjectSpec(name_or_path, MJCF_DIR / "objects" / file, quat, name_or_path in SEEN)
    path = Path(name_or_path)
    if path.suffix.lower() == ".xml" or path.exists():
        if not path.is_file():
            raise ObjectError(f"object file {path} does not exist")
        load_object_spec(path)  # validates
        return ObjectSpec(path.stem, path.resolve())
    raise ObjectError(
        f"unknown object {str(name_or_path)!r}: known objects are {', '.join(known_objects())}, "
        "or give a path to an MJCF file (.xml)"
    )


def load_object_spec(path: Path) -> mujoco.MjSpec:
    """Parse an object file and check the object rules (README); ObjectError names the rule."""
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with the XML parser's message
        raise ObjectError(f"malformed MJCF in {path}: {exc}") from None
    bodies = list(spec.worldbody.bodies)
    if len(bodies) != 1:
        raise ObjectError(f"{path}: the worldbody must hold exactly one body, found {len(bodies)}")
    body = bodies[0]
    if [g for g in spec.worldbody.geoms]:
        raise ObjectError(
            f"{path}: geoms directly in the worldbody are not allowed; put them in the body"
        )
    free = [j for j in body.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1 or len(list(body.joints)) != 1:
        raise ObjectError(
            f"{path}: body {body.name!r} needs exactly one <freejoint/> and no other joint"
        )
    if list(body.bodies):
        raise ObjectError(f"{path}: body {body.name!r} must not have child bodies")
    geoms = list(body.geoms)
    if not geoms:
        raise ObjectError(f"{path}: body {body.name!r} has no geoms")
    for g in geoms:
        if g.type not in _ALLOWED_GEOMS:
            kind = str(g.type).split("_")[-1].lower()
            raise ObjectError(
                f"{path}: geom type {kind!r} is not allowed (MJX cannot collide it with boxes); "
                "use sphere, capsule, box or a convex mesh"
            )
        if not (np.isfinite(g.mass) and g.mass > 0) and not body.explicitinertial:
            raise ObjectError(
                f'{path}: every geom needs a positive mass="..." (geom {g.name or "#"} has '
                f"mass {g.mass:g})"
            )
    if not body.name:
        body.name = path.stem
    _check_size(spec, path)
    return spec


def object_extent(spec: mujoco.MjSpec) -> np.ndarray:
    """Size [3] (m) of the axis-aligned box around the object's geoms in its body frame."""
    m = spec.copy().compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    corners = []
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    for g in range(m.ngeom):
        c, h = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        local = c + signs * h  # [8, 3] in the geom's frame
        corners.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
    pts = np.concatenate(corners)
    return pts.max(0) - pts.min(0)


def _check_size(spec: mujoco.MjSpec, path: Path) -> None:
    """The object fits in the camera's view of the table and under the gripper's approach."""
    ext = object_extent(spec)
    if max(ext[0], ext[1]) > MAX_OBJECT[0] or ext[2] > MAX_OBJECT[1]:
        raise ObjectError(
            f"{path}: the object is {ext[0]:.3f} x {ext[1]:.3f} x {ext[2]:.3f} m; at most "
            f"{MAX_OBJECT[0]} m across (the camera's view) and {MAX_OBJECT[1]} m tall"
        )
