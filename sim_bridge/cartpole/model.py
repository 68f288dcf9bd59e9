"""The cart-pole MJCF assembled with mujoco.MjSpec from a configs/cartpole.toml table."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from robot_stack.config import Config


@dataclass(frozen=True)
class CartPoleParams:
    """Physical parameters (SI); theta = 0 upright, positive tips the pole towards +x."""

    cart_mass: float
    pole_mass: float
    pole_com: float
    pole_inertia: float
    pole_length: float
    cart_damping: float
    pole_damping: float
    gravity: float
    force_max: float
    track_half_length: float

    @classmethod
    def from_config(cls, cfg: Config) -> "CartPoleParams":
        body, limits = cfg.table("body"), cfg.table("limits")
        return cls(
            cart_mass=body.positive("cart_mass"), pole_mass=body.positive("pole_mass"),
            pole_com=body.positive("pole_com"), pole_inertia=body.positive("pole_inertia"),
            pole_length=body.positive("pole_length"),
            cart_damping=body.number("cart_damping", min=0.0), pole_damping=body.number("pole_damping", min=0.0),
            gravity=body.positive("gravity"),
            force_max=limits.positive("force_max"), track_half_length=limits.positive("track_half_length"),
        )


def build_cartpole_model(p: CartPoleParams, timestep: float) -> mujoco.MjModel:
    """Compile the cart-pole: slide joint `cart` (qpos 0), hinge `pole` (qpos 1), motor `force`."""
    spec = mujoco.MjSpec()
    spec.modelname = "cartpole"
    spec.option.timestep = timestep
    spec.option.gravity = [0.0, 0.0, -p.gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    world = spec.worldbody
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[p.track_half_length, 0.01, 0.01],
                   contype=0, conaffinity=0)
    cart = world.add_body(name="cart")
    cart.mass = p.cart_mass
    cart.inertia = [1e-3, 1e-3, 1e-3]
    cart.explicitinertial = True
    cart.add_joint(name="cart", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1.0, 0.0, 0.0],
                   damping=p.cart_damping, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   range=[-p.track_half_length, p.track_half_length])
    cart.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.05, 0.05], contype=0, conaffinity=0,
                  mass=0.0)
    pole = cart.add_body(name="pole")
    pole.mass = p.pole_mass
    pole.ipos = [0.0, 0.0, p.pole_com]
    pole.inertia = [p.pole_inertia, p.pole_inertia, 1e-6]
    pole.explicitinertial = True
    pole.add_joint(name="pole", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0], damping=p.pole_damping)
    pole.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0, p.pole_length], size=[0.01, 0, 0],
                  contype=0, conaffinity=0, mass=0.0)
    spec.add_actuator(name="force", target="cart", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-p.force_max, p.force_max])
    return spec.compile()
