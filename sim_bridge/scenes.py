"""MuJoCo scenes assembled in code (mjSpec) from parts; every number in configs/scenes/.

Scenes:

- `b1_z1`: the generated B1 + Z1 robot MJCF (robot_stack/models/b1_z1_description.py)
  on a floor; keyframe 0 (`home`) is the standing posture.
- `b1_z1_load`: + a `load` body (child of the tool point's body, centred on it).
- `b1_z1_door`: + a hinged `door` (joint `door_hinge`) whose `door_handle` site is at the
  tool point in the home posture, held by a `grasp` equality constraint. An optional
  `[door_stop]` table (none in the scene file: without it the scene is as before) puts a
  stop on the hinge: its range's upper end at `angle` [rad] with the limit's `solref`
  ([s, damping ratio], default [0.005, 1.0]: stiffer than MuJoCo's default 0.02 s, so the door
  presses into it by about a tenth of a degree rather than a degree).
- `ballbot`: ball (free joint `ball_joint`) rolling on the floor, `base` on a ball joint
  (`base_joint`) at the ball centre with three motors (`motor_x/y/z`, torque about the
  base's axes on the base and its opposite on the ball), and a 3-DoF arm.

A scene config may say `extends = "<other scene>"`: it is deep-merged over that one.
`build(name, **overrides)` deep-merges keyword overrides over the config: a keyword names
a top-level table and takes a dict (`build("b1_z1_door", door={"damping": 2.0})`), or a
top-level value.
"""

from __future__ import annotations

import copy
from typing import Any

import mujoco
import numpy as np

from robot_stack.config import Config, ConfigError, repo_configs_dir

SCENE_NAMES = ("b1_z1", "b1_z1_load", "b1_z1_door", "ballbot")


def _deep_merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


#: Tables an override may add although the scene file does not hold them.
_OPTIONAL_TABLES = ("perturbation", "door_stop")


def merge_overrides(data: dict, overrides: dict, source: str, optional: tuple[str, ...] = (),
                    path: str = "") -> dict:
    """`data` with `overrides` deep-merged; a key the config does not hold is a ConfigError
    (a typo must not pass silently), except top-level tables named in `optional`."""
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        where = f"{path}.{key}" if path else key
        if isinstance(value, Config):
            value = value.to_dict()
        if key not in out:
            if path or key not in optional:
                raise ConfigError(f"{source}: override '{where}' names no key of the config "
                                  f"(keys here: {sorted(out)})")
            out[key] = copy.deepcopy(value)
        elif isinstance(out[key], dict) and isinstance(value, dict):
            out[key] = merge_overrides(out[key], value, source, (), where)
        elif isinstance(out[key], dict) or isinstance(value, dict):
            raise ConfigError(f"{source}: override '{where}' mixes a table and a value")
        else:
            out[key] = copy.deepcopy(value)
    return out


def scene_config(name: str, **overrides: Any) -> Config:
    """The validated-on-use config of scene `name`, with `extends` resolved and overrides merged."""
    if name not in SCENE_NAMES:
        raise ConfigError(f"unknown scene {name!r}; expected one of {list(SCENE_NAMES)}")
    path = repo_configs_dir() / "scenes" / f"{name}.toml"
    cfg = Config.load(path)
    data = cfg.to_dict()
    chain = [name]
    while "extends" in data:
        parent = data.pop("extends")
        if not isinstance(parent, str) or parent not in SCENE_NAMES or parent in chain:
            raise ConfigError(f"{path}: key 'extends' must name another scene, got {parent!r}")
        chain.append(parent)
        data = _deep_merge(Config.load(repo_configs_dir() / "scenes" / f"{parent}.toml").to_dict(), data)
    data = merge_overrides(data, overrides, str(path), _OPTIONAL_TABLES)
    data["scene"] = name
    return Config(data, source=str(path) + (" (+ overrides)" if overrides else ""))


def build(name: str, **overrides: Any) -> mujoco.MjModel:
    """Compile scene `name` (see module docstring) into a MuJoCo model."""
    return build_from_config(scene_config(name, **overrides))


def build_from_config(cfg: Config) -> mujoco.MjModel:
    """Compile a scene from its (resolved) config."""
    return build_spec(cfg).compile()


def build_spec(cfg: Config) -> mujoco.MjSpec:
    """The scene's mjSpec (keyframe `home` included), not compiled."""
    name = cfg.string("scene", choices=SCENE_NAMES)
    if name == "ballbot":
        spec = _ballbot_spec(cfg)
    else:
        spec = _b1_z1_spec(cfg)
        if name == "b1_z1_load":
            _add_load(spec, cfg)
        elif name == "b1_z1_door":
            _add_door(spec, cfg)
    return spec


# -- shared parts ----------------------------------------------------------------------
def _apply_physics(spec: mujoco.MjSpec, cfg: Config) -> None:
    phys = cfg.table("physics")
    spec.option.timestep = phys.positive("timestep")
    integrators = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
                   "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
    spec.option.integrator = integrators[phys.string("integrator", choices=list(integrators))]
    spec.option.gravity = phys.vector("gravity", length=3)
    cones = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
    spec.option.cone = cones[phys.string("cone", choices=list(cones))]
    spec.option.impratio = phys.positive("impratio")
    spec.option.noslip_iterations = phys.integer("noslip_iterations", 0, min=0)


def _add_floor(spec: mujoco.MjSpec, cfg: Config, condim: int = 3) -> None:
    floor = cfg.table("floor")
    friction = floor.vector("friction", length=3)
    if min(friction) < 0.0:
        raise ConfigError(f"{floor.source}: key '{floor.path}.friction' must be >= 0, got {friction}")
    geom = spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                   size=floor.vector("size", length=3), friction=friction, condim=condim)
    if "solref" in floor:
        solref = floor.vector("solref", length=2)
        if solref[0] < 2.0 * cfg.table("physics").positive("timestep"):
            raise ConfigError(f"{floor.source}: key '{floor.path}.solref' time constant must be >= 2 timesteps")
        geom.solref = solref
        geom.priority = 1  # the floor's solref wins in its contacts


def _set_home_key(spec: mujoco.MjSpec, qpos_by_joint: dict[str, np.ndarray]) -> None:
    """Add keyframe `home`: qpos0 with the given joints' values (joint name -> qpos slice)."""
    model = spec.compile()
    qpos = model.qpos0.copy()
    for jname, value in qpos_by_joint.items():
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)
        if j < 0:
            raise ConfigError(f"home posture names joint {jname!r}, which is not in the scene")
        adr = model.jnt_qposadr[j]
        value = np.atleast_1d(np.asarray(value, dtype=float))
        qpos[adr:adr + value.size] = value
    spec.add_key(name="home", qpos=qpos, ctrl=np.zeros(model.nu))


# -- B1 + Z1 ---------------------------------------------------------------------------------
def _b1_z1_home(cfg: Config) -> dict[str, np.ndarray]:
    robot = cfg.table("robot")
    home = robot.table("home")
    quat = np.asarray(home.vector("base_quat_wxyz", length=4))
    if not np.isclose(np.linalg.norm(quat), 1.0, atol=1e-6):
        raise ConfigError(f"{home.source}: key '{home.path}.base_quat_wxyz' must be a unit quaternion")
    out = {robot.string("free_joint"): np.concatenate([home.vector("base_pos", length=3), quat])}
    joints = home.table("joint_q")
    for j in joints.keys():
        out[j] = np.array([joints.number(j)])
    return out


def _b1_z1_spec(cfg: Config) -> mujoco.MjSpec:
    from robot_stack.models.b1_z1_description import b1_z1_mjcf_path

    spec = mujoco.MjSpec.from_file(str(b1_z1_mjcf_path(cfg.table("robot"))))
    spec.modelname = cfg.string("scene")
    _apply_physics(spec, cfg)
    _add_floor(spec, cfg)
    if cfg.string("scene") != "b1_z1_door":  # the door scene adds the key after placing the door
        _set_home_key(spec, _b1_z1_home(cfg))
    return spec


def _tool_point(spec: mujoco.MjSpec, cfg: Config):
    tp = cfg.table("robot").table("tool_point")
    return tp.string("name"), tp.string("body"), np.asarray(tp.vector("pos", length=3))


def _add_load(spec: mujoco.MjSpec, cfg: Config) -> None:
    load = cfg.table("load")
    mass, radius = load.positive("mass"), load.positive("radius")
    _, body_name, pos = _tool_point(spec, cfg)
    parent = spec.body(body_name)
    body = parent.add_body(name="load", pos=pos)
    body.explicitinertial = True
    body.mass = mass
    body.ipos = [0.0, 0.0, 0.0]
    body.inertia = [0.4 * mass * radius**2] * 3
    body.add_geom(name="load_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0],
                  contype=0, conaffinity=0, mass=0.0, rgba=[0.9, 0.4, 0.1, 1.0])
    body.add_site(name="load", size=[0.01, 0, 0])


def door_friction_torque(door: Config, gravity: float) -> float:
    """Coulomb friction torque [N m] of the door hinge: mu m_box g l_box + hinge friction."""
    return (door.number("box_friction_coefficient", min=0.0) * door.number("box_mass", min=0.0)
            * gravity * door.number("box_lever", min=0.0) + door.number("hinge_friction_torque", min=0.0))


def door_hinge_inertia(door: Config) -> float:
    """Moment of inertia [kg m^2] of the door about its hinge axis: uniform panel and handle
    bar (boxes) plus the box as a point mass at (panel_thickness, box_lever) from the hinge."""
    w, t = door.positive("panel_width"), door.positive("panel_thickness")
    m_p = door.positive("panel_mass")
    s, lever, a = door.positive("handle_standoff"), door.positive("handle_lever"), door.positive("handle_size")
    m_h = door.positive("handle_mass")
    panel = m_p * (w**2 + t**2) / 12.0 + m_p * ((w / 2) ** 2 + (t / 2) ** 2)
    handle = m_h * (s**2 + a**2) / 12.0 + m_h * ((s / 2) ** 2 + lever**2)
    box = door.number("box_mass", min=0.0) * (door.number("box_lever", min=0.0) ** 2 + t**2)
    return panel + handle + box


def door_geometry(cfg: Config, tool_point_world: np.ndarray) -> dict[str, Any]:
    """Hinge position [m, world], hinge axis, handle offset from the hinge [m] (door at angle 0)."""
    door = cfg.table("door")
    side = {"left": 1.0, "right": -1.0}[door.string("hinge_side", choices=["left", "right"])]
    standoff = door.positive("handle_standoff")
    lever = door.positive("handle_lever")
    if lever > door.positive("panel_width"):
        raise ConfigError(f"{door.source}: key '{door.path}.handle_lever' exceeds the panel width")
    hinge = np.array([tool_point_world[0] + standoff, tool_point_world[1] + side * lever, 0.0])
    handle = np.array([-standoff, -side * lever, tool_point_world[2]])  # in the door frame
    return {"side": side, "hinge_pos": hinge, "axis": np.array([0.0, 0.0, -side]), "handle_pos": handle}


def _add_door(spec: mujoco.MjSpec, cfg: Config) -> None:
    door = cfg.table("door")
    home = _b1_z1_home(cfg)
    # Where the tool point is in the home posture.
    model = spec.compile()
    data = mujoco.MjData(model)
    for jname, value in home.items():
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)
        if j < 0:
            raise ConfigError(f"home posture names joint {jname!r}, which is not in the scene")
        data.qpos[model.jnt_qposadr[j]:model.jnt_qposadr[j] + value.size] = value
    mujoco.mj_kinematics(model, data)
    tp_name, tp_body, _ = _tool_point(spec, cfg)
    tp_world = data.site(tp_name).xpos.copy()

    geo = door_geometry(cfg, tp_world)
    side = geo["side"]
    width, height, thick = door.positive("panel_width"), door.positive("panel_height"), door.positive("panel_thickness")
    gap = door.number("panel_bottom_gap", min=0.0)
    standoff = door.positive("handle_standoff")
    hsize = door.positive("handle_size")
    lo, hi = door.vector("angle_range", length=2)
    if not lo < 0.0 < hi:
        raise ConfigError(f"{door.source}: key '{door.path}.angle_range' must contain 0")
    limit = {}
    if "door_stop" in cfg:
        stop = cfg.table("door_stop")
        hi = min(hi, stop.positive("angle"))
        solref = stop.vector("solref", [0.005, 1.0], length=2)
        if solref[0] < 2.0 * cfg.table("physics").positive("timestep"):
            raise ConfigError(f"{stop.source}: key '{stop.path}.solref' time constant must be >= 2 timesteps")
        limit["solref_limit"] = solref
    body = spec.worldbody.add_body(name="door", pos=geo["hinge_pos"])
    body.add_joint(name="door_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=geo["axis"],
                   range=[lo, hi], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   damping=door.number("damping", min=0.0), stiffness=door.number("stiffness", min=0.0),
                   springref=0.0, frictionloss=door_friction_torque(door, -cfg.table("physics").vector("gravity", length=3)[2]),
                   **limit)
    body.add_geom(name="door_panel", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[thick / 2, width / 2, height / 2], pos=[thick / 2, -side * width / 2, gap + height / 2],
                  mass=door.positive("panel_mass"), rgba=[0.6, 0.45, 0.3, 1.0])
    hp = geo["handle_pos"]
    body.add_geom(name="door_handle_bar", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[standoff / 2, hsize / 2, hsize / 2], pos=[hp[0] / 2, hp[1], hp[2]],
                  mass=door.positive("handle_mass"), rgba=[0.8, 0.8, 0.8, 1.0])
    body.add_site(name="door_handle", pos=hp, size=[0.01, 0, 0])
    box_mass = door.number("box_mass", min=0.0)
    box = body.add_body(name="door_box", pos=[thick, -side * door.number("box_lever", min=0.0), 0.0])
    box.explicitinertial = True
    box.mass = box_mass
    box.ipos = [0.0, 0.0, 0.0]
    box.inertia = [0.0, 0.0, 0.0]
    # The gripper sits on the handle: the grasp constraint holds them, contacts would fight it.
    for robot_body in ("link06", "gripperStator", "gripperMover"):
        spec.add_exclude(bodyname1=robot_body, bodyname2="door")
    grasp = door.string("grasp", choices=["connect", "weld", "none"])
    if grasp != "none":
        eq_type = mujoco.mjtEq.mjEQ_CONNECT if grasp == "connect" else mujoco.mjtEq.mjEQ_WELD
        solref = door.vector("grasp_solref", length=2)
        if solref[0] < 2.0 * cfg.table("physics").positive("timestep"):
            raise ConfigError(f"{door.source}: key '{door.path}.grasp_solref' time constant must be >= 2 timesteps")
        spec.add_equality(name="grasp", type=eq_type, objtype=mujoco.mjtObj.mjOBJ_SITE,
                          name1=tp_name, name2="door_handle", solref=solref)
    _set_home_key(spec, home)


# -- ballbot ---------------------------------------------------------------------------------
def ballbot_parameters(cfg: Config):
    """BallbotParameters of a ballbot scene config, with its `[perturbation]` (if any) applied."""
    from robot_stack.models.ballbot_description import BallbotParameters, perturbed

    params = BallbotParameters.from_config(cfg.table("robot"))
    if "perturbation" in cfg:
        params = perturbed(params, cfg.table("perturbation"))
    return params


def _ballbot_spec(cfg: Config) -> mujoco.MjSpec:
    p = ballbot_parameters(cfg)
    spec = mujoco.MjSpec()
    spec.modelname = "ballbot"
    spec.compiler.degree = False
    _apply_physics(spec, cfg)
    _add_floor(spec, cfg, condim=4)
    r = p.ball_radius
    ball = spec.worldbody.add_body(name="ball", pos=[0.0, 0.0, r])
    ball.add_freejoint(name="ball_joint")
    ball.explicitinertial = True
    ball.mass = p.ball_mass
    ball.ipos = [0.0, 0.0, 0.0]
    ball.inertia = [p.ball_inertia] * 3
    ball.add_geom(name="ball_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], mass=0.0,
                  condim=4, rgba=[0.2, 0.2, 0.2, 1.0])
    # Base frame at the ball centre (the ball joint's centre); the OCS2 base frame is the
    # `base_frame` site `base_frame_height` above it.
    h = p.base_frame_height
    base = ball.add_body(name="base")
    base.add_joint(name="base_joint", type=mujoco.mjtJoint.mjJNT_BALL)
    base.explicitinertial = True
    base.mass = p.base.mass
    base.ipos = np.array(p.base.com) + [0.0, 0.0, h]
    base.inertia = p.base.diag_inertia
    visual = cfg.table("visual")
    shell_h = visual.positive("base_shell_half_height")
    base.add_geom(name="base_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[visual.positive("base_shell_radius"), shell_h, 0],
                  pos=[0.0, 0.0, h + shell_h], mass=0.0, rgba=[0.5, 0.6, 0.8, 1.0])
    arm_radius = visual.positive("arm_link_radius")
    base.add_site(name="base_frame", pos=[0.0, 0.0, h], size=[0.01, 0, 0])
    for i, axis_name in enumerate("xyz"):
        gear = np.zeros(6)
        gear[i] = 1.0
        spec.add_actuator(name=f"motor_{axis_name}", target="base_joint", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=gear, ctrllimited=True,
                          ctrlrange=[-p.motor_torque_limit, p.motor_torque_limit])
    parent, pos0 = base, np.array([0.0, 0.0, h])
    for k, (jname, lname, pos, axis, link, rng, lim) in enumerate(zip(
            p.arm_joint_names, p.arm_link_names, p.arm_joint_pos, p.arm_axis, p.arm_links, p.arm_range,
            p.arm_torque_limit)):
        body = parent.add_body(name=lname, pos=np.asarray(pos) + (pos0 if k == 0 else 0.0))
        body.add_joint(name=jname, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis, range=list(rng),
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE)
        body.explicitinertial = True
        body.mass = link.mass
        body.ipos = link.com
        body.inertia = link.diag_inertia
        if np.linalg.norm(link.com) > 0.0:
            body.add_geom(name=f"{lname}_geom", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=np.concatenate([np.zeros(3), 2.0 * np.asarray(link.com)]),
                          size=[arm_radius, 0, 0], mass=0.0, contype=0, conaffinity=0, rgba=[0.8, 0.5, 0.2, 1.0])
        spec.add_actuator(name=jname, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0],
                          ctrllimited=True, ctrlrange=[-lim, lim])
        parent = body
    parent.add_site(name=p.end_effector_name, pos=p.end_effector_pos, size=[0.01, 0, 0])

    home = cfg.table("robot").table("home")
    n_arm = len(p.arm_joint_names)
    q_home = np.concatenate([home.vector("ball_xy", length=2), home.vector("base_zyx", length=3),
                             home.vector("arm_q", length=n_arm)])
    from robot_stack.models.state_conversion import quat_wxyz_from_rotation, rotation_from_zyx

    qpos_by_joint = {"ball_joint": np.array([q_home[0], q_home[1], r, 1.0, 0.0, 0.0, 0.0]),
                     "base_joint": quat_wxyz_from_rotation(rotation_from_zyx(q_home[2:5]))}
    for jname, value in zip(p.arm_joint_names, q_home[5:]):
        qpos_by_joint[jname] = np.array([value])
    _set_home_key(spec, qpos_by_joint)
    return spec
