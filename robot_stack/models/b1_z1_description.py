"""The robot-only MJCF of Unitree B1 + Z1, generated from example-robot-data's URDF.

MuJoCo's URDF import of `b1-z1.urdf` needs four fixes (docs/platform-notes.md), made here
with `mujoco.MjSpec` and written once to a cache outside the repository:

1. the gripper's two STL collision meshes use `package://` paths MuJoCo cannot
   resolve: each is replaced by the box bounding the STL's vertices in its link frame;
2. the dummy `base` link's inertia is singular: replaced by a regular one from config;
3. the root is welded to the world: a free joint is added on `base`;
4. link pairs the SRDF marks as never colliding (the calf rotors sit inside the trunk
   box) are excluded from contact.

It also adds torque actuators on every joint (limits = the URDF's efforts), a
`tool_point` site at the gripper, and keeps every link as its own body
(`fusestatic = False`), so frame names match the URDF (`FL_foot`, `gripperStator`, ...).

Why a generated cache and not a committed file: the generator is short, fast (tens of
ms) and deterministic, and the source URDF ships with an installed package; the cache
file name is a hash of the URDF, SRDF, STL bounds, the `[robot]` config table, this
module's version and MuJoCo's version, so a change in any of them regenerates it.
MuJoCo and Pinocchio (`pin.buildModelFromMJCF`) both read this one file.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from robot_stack.config import Config, ConfigError, repo_configs_dir

#: Bump when the generator's output changes for the same inputs.
GENERATOR_VERSION = "1"

_STL_HEADER_BYTES = 80
_STL_TRIANGLE_DTYPE = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])


def cache_dir() -> Path:
    """Where generated artefacts go: $ROBOT_STACK_CACHE, else ~/.cache/robot_stack."""
    root = os.environ.get("ROBOT_STACK_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "robot_stack"
    return base


def example_robot_data_dir() -> Path:
    """The `robots/` folder of the installed example-robot-data package."""
    import importlib.util

    import sys
    candidates = []
    for entry in sys.path:
        candidates.append(Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots")
    spec = importlib.util.find_spec("example_robot_data")
    if spec is not None and spec.origin:
        candidates.append(Path(spec.origin).resolve().parents[1] / "cmeel.prefix" / "share" / "example-robot-data" / "robots")
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError("example-robot-data is not installed (no cmeel.prefix/share/example-robot-data/robots)")


def robot_config(name: str = "b1_z1") -> Config:
    """The `[robot]` table of configs/scenes/<name>.toml."""
    return Config.load(repo_configs_dir() / "scenes" / f"{name}.toml").table("robot")


def stl_bounds(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) corners [m] of a binary STL's vertices, in the mesh's own frame."""
    data = path.read_bytes()
    if len(data) < _STL_HEADER_BYTES + 4:
        raise ValueError(f"{path}: too short for a binary STL")
    n = int.from_bytes(data[_STL_HEADER_BYTES:_STL_HEADER_BYTES + 4], "little")
    if len(data) != _STL_HEADER_BYTES + 4 + n * _STL_TRIANGLE_DTYPE.itemsize:
        raise ValueError(f"{path}: not a binary STL (size does not match {n} triangles)")
    tri = np.frombuffer(data, dtype=_STL_TRIANGLE_DTYPE, count=n, offset=_STL_HEADER_BYTES + 4)
    v = tri["vertices"].reshape(-1, 3).astype(float)
    return v.min(axis=0), v.max(axis=0)


def _srdf_disabled_pairs(srdf_text: str) -> list[tuple[str, str]]:
    root = ET.fromstring(srdf_text)
    return [(e.get("link1"), e.get("link2")) for e in root.iter("disable_collisions")]


_MESH_COLLISION = re.compile(
    r"<collision>\s*<geometry>\s*<mesh\s+filename=\"package://[^\"]*/(?P<file>[^/\"]+\.STL)\"[^>]*/>\s*</geometry>\s*</collision>",
    re.IGNORECASE)


def _links_with_mesh_collision(urdf_text: str) -> dict[str, str]:
    """{link name: STL file name} for links whose collision is a package:// mesh."""
    out: dict[str, str] = {}
    root = ET.fromstring(urdf_text)
    for link in root.iter("link"):
        for col in link.findall("collision"):
            mesh = col.find("geometry/mesh")
            if mesh is not None and mesh.get("filename", "").startswith("package://"):
                if col.find("origin") is not None:
                    raise ValueError(f"link {link.get('name')}: mesh collision with an <origin> is not handled")
                out[link.get("name")] = mesh.get("filename").rsplit("/", 1)[-1]
    return out


def build_b1_z1_spec(cfg: Config | None = None):
    """The robot-only `mujoco.MjSpec` (not compiled), from the `[robot]` config table."""
    import mujoco

    cfg = cfg if cfg is not None else robot_config("b1_z1")
    robots = example_robot_data_dir()
    urdf_path = robots / cfg.string("urdf")
    srdf_path = robots / cfg.string("srdf")
    mesh_dir = robots / cfg.string("collision_mesh_dir")
    for p, key in ((urdf_path, "urdf"), (srdf_path, "srdf"), (mesh_dir, "collision_mesh_dir")):
        if not p.exists():
            raise ConfigError(f"{cfg.source}: key '{cfg.path}.{key}' points to a missing path {p}")
    urdf_text = urdf_path.read_text()
    mesh_links = _links_with_mesh_collision(urdf_text)
    stripped = _MESH_COLLISION.sub("", urdf_text)

    spec = mujoco.MjSpec.from_string(stripped)
    spec.compiler.fusestatic = False
    spec.compiler.discardvisual = True
    spec.compiler.degree = False
    spec.modelname = "b1_z1"

    # (2) regular inertia on the dummy root link, (3) free joint.
    root = spec.body(cfg.string("root_body"))
    if root is None:
        raise ConfigError(f"{cfg.source}: key '{cfg.path}.root_body' names no body of the URDF")
    mass = cfg.positive("base_link_mass")
    diag = cfg.vector("base_link_diag_inertia", length=3)
    if min(diag) <= 0.0:
        raise ConfigError(f"{cfg.source}: key '{cfg.path}.base_link_diag_inertia' must be positive")
    root.mass = mass
    root.fullinertia = [np.nan] * 6
    root.inertia = diag
    root.iquat = [1.0, 0.0, 0.0, 0.0]
    root.ipos = [0.0, 0.0, 0.0]
    root.add_freejoint(name=cfg.string("free_joint"))

    # (1) boxes bounding the gripper's collision meshes.
    for link, stl in mesh_links.items():
        lo, hi = stl_bounds(mesh_dir / stl)
        body = spec.body(link)
        body.add_geom(name=f"{link}_collision_box", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=(hi - lo) / 2.0, pos=(hi + lo) / 2.0)

    # (4) SRDF's disabled collision pairs.
    body_names = {b.name for b in spec.bodies}
    for a, b in _srdf_disabled_pairs(srdf_path.read_text()):
        if a in body_names and b in body_names:
            spec.add_exclude(bodyname1=a, bodyname2=b)

    # Joint dynamics from config, torque actuators at the URDF's effort limits.
    damping_scale = cfg.number("joint_damping_scale", min=0.0)
    friction_scale = cfg.number("joint_frictionloss_scale", min=0.0)
    armature = cfg.number("joint_armature", min=0.0)
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_FREE:
            continue
        j.damping = j.damping * damping_scale
        j.frictionloss = j.frictionloss * friction_scale
        j.armature = armature
        lo, hi = j.actfrcrange
        if not hi > 0.0:
            raise ValueError(f"joint {j.name}: the URDF gives no effort limit")
        spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          ctrllimited=True, ctrlrange=[lo, hi], gear=[1, 0, 0, 0, 0, 0])

    # Tool point.
    tp = cfg.table("tool_point")
    tp_body = spec.body(tp.string("body"))
    if tp_body is None:
        raise ConfigError(f"{tp.source}: key '{tp.path}.body' names no body")
    tp_body.add_site(name=tp.string("name"), pos=tp.vector("pos", length=3), size=[0.01, 0, 0])
    imu = spec.body(cfg.table("imu").string("body"))
    if imu is None:
        raise ConfigError(f"{cfg.source}: key '{cfg.path}.imu.body' names no body")
    imu.add_site(name="imu", size=[0.01, 0, 0])
    return spec


def _cache_key(cfg: Config) -> str:
    import mujoco

    robots = example_robot_data_dir()
    h = hashlib.sha256()
    for key in ("urdf", "srdf"):
        h.update((robots / cfg.string(key)).read_bytes())
    mesh_dir = robots / cfg.string("collision_mesh_dir")
    for stl in sorted(_links_with_mesh_collision((robots / cfg.string("urdf")).read_text()).values()):
        h.update(stl.encode())
        h.update(np.concatenate(stl_bounds(mesh_dir / stl)).tobytes())
    h.update(json.dumps(cfg.to_dict(), sort_keys=True).encode())
    h.update(GENERATOR_VERSION.encode())
    h.update(mujoco.__version__.encode())
    return h.hexdigest()[:16]


_PATHS: dict[tuple[str, str], Path] = {}  # (cache dir, config json) -> generated file, per process


def b1_z1_mjcf_path(cfg: Config | None = None) -> Path:
    """Path of the generated robot-only MJCF (generated on first use, then cached)."""
    cfg = cfg if cfg is not None else robot_config("b1_z1")
    memo_key = (str(cache_dir()), json.dumps(cfg.to_dict(), sort_keys=True))
    known = _PATHS.get(memo_key)
    if known is not None and known.is_file():
        return known
    path = cache_dir() / "robots" / f"b1_z1-{_cache_key(cfg)}.xml"
    _PATHS[memo_key] = path
    if path.is_file():
        return path
    spec = build_b1_z1_spec(cfg)
    spec.compile()  # validate before writing
    xml = spec.to_xml()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(xml)
    os.replace(tmp, path)  # atomic: concurrent builders never read a half-written file
    return path
