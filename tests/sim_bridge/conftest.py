"""Shared helpers for the plant tests: a standing controller for B1 + Z1."""

import numpy as np
import pinocchio as pin
import pytest

from robot_stack.models import robot

FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")


def standing_feedforward(q_pin: np.ndarray) -> np.ndarray:
    """Joint torques [N m] (Pinocchio joint order) holding B1 + Z1 still on four feet at q_pin.

    Static balance g(q) = S^T tau + J_c^T f: the minimum-norm foot forces f carry the
    base's share of gravity, the joints supply the rest.
    """
    model = robot("b1_z1")
    data = model.createData()
    g = pin.computeGeneralizedGravity(model, data, q_pin)
    pin.computeJointJacobians(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    Jc = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(f, pin.FrameType.BODY),
                                         pin.LOCAL_WORLD_ALIGNED)[0:3] for f in FEET])
    f = np.linalg.lstsq(Jc[:, 0:6].T, g[0:6], rcond=None)[0]
    return g[6:] - Jc[:, 6:].T @ f


def make_standing_controller(plant, feedforward: bool = True):
    """sensors -> tau: the scene config's joint PD about `home`, plus gravity feedforward."""
    from sim_bridge.standing_pd import standing_pd

    ff = standing_feedforward(plant.outputs()["ground_truth"]["q_pin"]) if feedforward else None  # home keyframe
    return standing_pd(plant, ff)


@pytest.fixture
def standing_controller():
    return make_standing_controller
