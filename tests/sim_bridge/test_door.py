"""The door: inertia, friction level and free decay against closed forms."""

import mujoco
import numpy as np
import pytest

from sim_bridge import scenes


def _door_inertia(door):
    """Hinge-axis inertia of panel + handle bar + box (uniform boxes, point box) [kg m^2]."""
    w, t, m_p = door["panel_width"], door["panel_thickness"], door["panel_mass"]
    panel = m_p * (w**2 + t**2) / 12 + m_p * ((w / 2) ** 2 + (t / 2) ** 2)
    s, l, a, m_h = door["handle_standoff"], door["handle_lever"], door["handle_size"], door["handle_mass"]
    handle = m_h * (s**2 + a**2) / 12 + m_h * ((s / 2) ** 2 + l**2)
    box = door["box_mass"] * (door["box_lever"] ** 2 + t**2)
    return panel + handle + box


def _free_door(gravity=(0.0, 0.0, 0.0), **door):
    # Vertical hinge: gravity plays no role for the door; without it the unpowered robot stays put.
    cfg = scenes.scene_config("b1_z1_door", door={"grasp": "none", **door}, physics={"gravity": list(gravity)})
    m = scenes.build_from_config(cfg)
    return m, cfg.table("door").to_dict()


def test_door_inertia_and_friction_from_the_box():
    g = 9.81
    m, door = _free_door(gravity=(0.0, 0.0, -g), box_mass=5.35, damping=0.0)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    dof = m.jnt_dofadr[m.joint("door_hinge").id]
    assert M[dof, dof] == pytest.approx(_door_inertia(door), rel=1e-9)
    assert scenes.door_hinge_inertia(scenes.scene_config("b1_z1_door", door=door).table("door")) == \
        pytest.approx(M[dof, dof], rel=1e-9)
    assert m.dof_frictionloss[dof] == pytest.approx(door["box_friction_coefficient"] * 5.35 * g * door["box_lever"])


@pytest.mark.parametrize("damping, stiffness", [(0.8, 20.0), (3.0, 5.0)])
def test_door_free_decay_matches_closed_form(damping, stiffness):
    m, door = _free_door(damping=damping, stiffness=stiffness, box_mass=0.0, hinge_friction_torque=0.0,
                         angle_range=[-1.0, 2.0])  # the swing must not reach the stops
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    j = m.joint("door_hinge").id
    qa, da = m.jnt_qposadr[j], m.jnt_dofadr[j]
    alpha0 = 0.5
    d.qpos[qa] = alpha0
    d.qpos[0] -= 3.0  # move the (weightless, unpowered) robot out of the door's swing
    I = _door_inertia(door)
    zeta_wn = damping / (2 * I)
    wn = np.sqrt(stiffness / I)
    wd = np.sqrt(wn**2 - zeta_wn**2)
    dt = m.opt.timestep
    errs, errs_discrete = [], []
    a_k, w_k = alpha0, 0.0  # MuJoCo's Euler step, damping implicit: (I + dt c) w' = I w - dt k a
    for k in range(3000):
        mujoco.mj_step(m, d)
        t = (k + 1) * dt
        exact = alpha0 * np.exp(-zeta_wn * t) * (np.cos(wd * t) + zeta_wn / wd * np.sin(wd * t))
        w_k = (I * w_k - dt * stiffness * a_k) / (I + dt * damping)
        a_k = a_k + dt * w_k
        errs.append(d.qpos[qa] - exact)
        errs_discrete.append(d.qpos[qa] - a_k)
    # the closed form, up to Euler's O(dt) error (0.1 % of the initial angle at 1 ms) ...
    assert np.max(np.abs(errs)) < 2e-3 * alpha0
    # ... and exactly the discrete-time recursion of that closed form's ODE
    assert np.max(np.abs(errs_discrete)) < 1e-9
    assert abs(d.qvel[da]) < 10.0  # sanity: no blow-up


def test_opening_swings_the_handle_toward_the_robot():
    m, _ = _free_door()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_kinematics(m, d)
    x_closed = d.site("door_handle").xpos[0]
    assert np.allclose(d.site("door_handle").xpos, d.site("tool_point").xpos, atol=1e-9)  # handle at the gripper
    d.qpos[m.jnt_qposadr[m.joint("door_hinge").id]] = 0.3
    mujoco.mj_kinematics(m, d)
    assert d.site("door_handle").xpos[0] < x_closed - 0.1


def test_grasp_holds_the_handle_at_the_tool_point(standing_controller):
    from sim_bridge.plant import Plant

    plant = Plant("door_friction_1p6kg")
    control = standing_controller(plant)
    out = plant.step(0.0)
    gap = 0.0
    for k in range(1, 1001):
        s = out["sensors"]
        out = plant.step(k * plant.dt, {"tau": control(s)})
        gap = max(gap, np.linalg.norm(plant.data.site("door_handle").xpos - plant.data.site("tool_point").xpos))
    assert gap < 2e-3  # soft equality constraint: millimetres at most


@pytest.mark.parametrize("box_mass", [1.6, 7.11])
def test_box_friction_holds_below_and_slips_above_its_torque(box_mass):
    """Coulomb friction of the dragged box: a torque below mu m g l barely moves the door,
    one above it accelerates the door at (tau - tau_f) / I."""
    g = 9.81
    m, door = _free_door(gravity=(0.0, 0.0, -g), box_mass=box_mass, damping=0.0, stiffness=0.0,
                         hinge_friction_torque=0.0, angle_range=[-1.0, 2.0])
    tau_f = door["box_friction_coefficient"] * box_mass * g * door["box_lever"]
    I = _door_inertia(door)
    j = m.joint("door_hinge").id
    qa, da = m.jnt_qposadr[j], m.jnt_dofadr[j]
    moved = {}
    for factor in (0.5, 2.0):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[0] -= 3.0  # robot out of the way; with gravity it falls there, harmlessly
        d.qpos[qa] = -0.3  # swing away from the robot
        for _ in range(200):
            d.qfrc_applied[da] = -factor * tau_f  # push toward negative angles, away from the robot
            mujoco.mj_step(m, d)
        moved[factor] = d.qpos[qa] + 0.3
        if factor == 2.0:
            t = 200 * m.opt.timestep
            expected = -0.5 * (factor * tau_f - tau_f) / I * t**2
            assert moved[factor] == pytest.approx(expected, rel=0.05)
    assert abs(moved[0.5]) < 1e-3 * abs(moved[2.0]) + 5e-4  # MuJoCo's friction is soft: it creeps a little
