"""The object interface of the B1 + Z1 manipulation core: what differs between a load and a door.

The core (loop.py, planner.py, nodes.py, process_set.py, scenario.py) runs the same plant,
estimator, RTI MPC and whole-body QP for every object; an object says

- where the robot starts and what the plant scene needs (`plant_overrides`, `arm_home`);
- its MPC: the OCP (the robot's rigid-body rows of rigid_body.py plus the object's own
  states, dynamics, costs and constraints), how its measured state enters the MPC state,
  its reference over the horizon and any per-tick parameters of its own;
- its error measurement: the acceleration filter on its measured state, the nominal
  dynamics the measured acceleration is compared with, and the input its plan applies;
- the whole-body QP's end-effector target from a plan knot;
- the ground-truth error model of a task (the ground_truth controller);
- its part of a run's summary and its tracking plot.

A new object needs only an implementation of `ManipulatedObject`, its settings (a
B1Z1ScenarioSettings subclass) and its scenario config (see the spring-loaded lever of
tests/scenarios/b1_z1/test_new_object.py).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning.error_model import ErrorModel
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.b1_z1.rigid_body import RigidBody


@dataclass(frozen=True)
class EndEffectorTarget:
    """The whole-body QP's end-effector task at one instant (world frame): position m, velocity
    m/s, acceleration m/s^2, and the force the gripper applies on the object (N)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    force_on_object: np.ndarray


class ManipulatedObject(ABC):
    """One object the robot manipulates (a point-mass load, a hinged door, ...).

    The object's MPC state follows the robot's 12 base states; its measured state is
    (object_q, object_v) as the plant's sensors give it. `phase` selects the reference:
    "run" (the scenario's reference) or "collect" (the training-data sweep).
    """

    #: the scenario name (configs/scenarios/<name>.toml)
    name: str
    #: names of the error model's inputs z and output(s), as task-data files record them
    input_names: list[str]
    output_names: list[str]
    #: the per-tick rows of the MPC node's recording (see nodes.py): object_q, object_v sizes
    n_object_q: int

    #: the MPC's joint limits (robot rows of the OCP), if the object's OCP has them
    joint_limits = None

    def __init__(self, settings, phase: str = "run", q0: np.ndarray | None = None) -> None:
        """`settings` the scenario's (a B1Z1ScenarioSettings subclass); `phase` "run" | "collect";
        q0 (26,) the start posture if known (the plant's; default the scene's home with `arm_home`)."""
        if phase not in ("run", "collect"):
            raise ValueError(f"phase must be 'run' or 'collect', got {phase!r}")
        self.settings = settings
        self.phase = phase

    # -- plant and start posture ------------------------------------------------------
    def arm_home(self) -> dict[str, float]:
        """Arm joints (name -> rad) of the start posture that differ from the scene's home."""
        return {}

    def start_configuration(self) -> np.ndarray:
        """The start posture q (26,): the scene's home with `arm_home` (the plant starts there)."""
        from robot_stack.scenarios.b1_z1.standing import standing_configuration

        return standing_configuration(self.arm_home())

    def plant_overrides(self) -> dict:
        """Task overrides of the plant (sim_bridge.tasks.load_task) that place the robot and object."""
        arm = self.arm_home()
        return {"scene_overrides": {"robot": {"home": {"joint_q": dict(arm)}}}} if arm else {}

    # -- error measurement ------------------------------------------------------------
    @abstractmethod
    def acceleration_filter(self) -> ConstantAccelerationFilter:
        """The filter that estimates the object's acceleration from its measured state."""

    @abstractmethod
    def measurement(self, input_names: list[str]) -> ErrorMeasurement:
        """y = the measured acceleration - the nominal object dynamics f_n(x_o, u_o), at z."""

    @abstractmethod
    def acceleration_of_interest(self, a_hat: np.ndarray) -> list[float]:
        """The filtered accelerations that y compares with f_n."""

    @abstractmethod
    def rest_input(self) -> np.ndarray:
        """The object input (f_ee, N, world) before any plan."""

    # -- MPC --------------------------------------------------------------------------
    @abstractmethod
    def build_ocp(self, body: RigidBody, error_model: ErrorModel, q0: np.ndarray) -> Ocp:
        """The OCP: the 12 base states, then the object's; the robot's inputs first."""

    @abstractmethod
    def mpc_state(self, x_base: np.ndarray, object_q: np.ndarray, object_v: np.ndarray) -> np.ndarray:
        """The MPC state (nx,) from the base state (12,) and the object's measured state."""

    @abstractmethod
    def set_origin(self, object_q: np.ndarray) -> None:
        """Anchor the reference at the object's measured position (relative references)."""

    @abstractmethod
    def reference(self, t_stages: np.ndarray) -> np.ndarray:
        """The object part of x_ref (n_stages, nx - 12) at the stage times t_stages (s)."""

    def stage_parameters(self, q: np.ndarray, x_base_ref: np.ndarray) -> dict[str, np.ndarray] | None:
        """Parameter blocks the OCP needs from the robot's configuration q at this tick (None: none);
        x_base_ref the base reference, (12,) standing or (N+1, 12) per stage while walking."""
        return None

    def guided_base_reference(self, base_ref: np.ndarray, ref: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """The base reference (n_stages, 12) while walking, from the gait's (`base_ref`: the anchor
        moving with the commanded velocity) and the object's reference `ref` (n_stages, nx - 12):
        unchanged by default (a carried object); an object fixed in the world may lead the base
        (the door keeps its handle where the arm reaches it)."""
        return base_ref

    def odometry_frame_state(self, object_q: np.ndarray, object_v: np.ndarray, q: np.ndarray,
                             v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The object's measured (world) state in the frame of the robot's estimated state (q, v),
        for a robot that walks on odometry (whose x, y drift from the world's): unchanged by
        default (an object fixed in the world, whose model is the world's)."""
        return object_q, object_v

    #: the object's MPC may be planned in a turned frame (planner.py's heading frame): its
    #: states and stage parameters rotate about z (rotate_object_states / rotate_stage_parameters)
    heading_frame = False

    def rotate_object_states(self, x_o: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The object's MPC states (..., nx - 12) in axes turned by R (3, 3; new = R old)."""
        raise NotImplementedError(f"{type(self).__name__} is not planned in a turned frame")

    def rotate_stage_parameters(self, params: dict[str, np.ndarray], R: np.ndarray) -> dict[str, np.ndarray]:
        """`stage_parameters` blocks in axes turned by R (none by default)."""
        return params

    def carried_reference(self, ref: np.ndarray, base_ref: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """The object part of x_ref (n_stages, nx - 12) while the base reference moves: `ref` from
        `reference` (relative to the anchor pose (12,) the base stood at), `base_ref` (n_stages,
        12) the moving base reference. Unchanged by default (an object fixed in the world, such
        as a door); a carried object follows the base."""
        return ref

    @abstractmethod
    def start_object_state(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The object's measured state (object_q, object_v) at the start posture q0, at rest."""

    @abstractmethod
    def grasp_point(self, object_q_true: np.ndarray) -> np.ndarray:
        """Where the gripper should be (3,) m, world, at the object's true position."""

    # -- whole-body QP ----------------------------------------------------------------
    @abstractmethod
    def end_effector_target(self, x: np.ndarray, u: np.ndarray, error_model: ErrorModel,
                            k: np.ndarray) -> EndEffectorTarget:
        """The end-effector task at the plan's interpolated state x and input u, with K = k."""

    def arm_reference(self, q: np.ndarray, v: np.ndarray, arm_q0: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(arm_q, arm_v) of the whole-body plan: the start posture's arm (arm_q0) by default."""
        return arm_q0, None

    # -- controllers ------------------------------------------------------------------
    #: controller names of this object beyond controllers.CONTROLLERS (e.g. the door's cautious ones)
    extra_controllers: tuple[str, ...] = ()

    @staticmethod
    def controller_overrides(name: str) -> list[str]:
        """Scenario --set overrides that the controller `name` implies (none by default)."""
        return []

    def caution(self, ocp: Ocp):
        """A robot_stack.mpc.backoff.StageBackoff of the OCP's cautious row (with `state_index`,
        the state it backs off), or None: no cautious row (the default)."""
        return None

    @abstractmethod
    def ground_truth_model(self, task: str, task_overrides: dict | None = None) -> tuple[ErrorModel, np.ndarray]:
        """The task's true error as an error model with its exact K (ValueError if not representable)."""

    # -- evaluation -------------------------------------------------------------------
    @abstractmethod
    def summarise(self, log) -> dict:
        """The object's tracking and cost figures of a run (a LoopLog)."""

    @abstractmethod
    def plot_tracking(self, ax, log) -> str:
        """Draw the object's state against its reference on a matplotlib axis; the PNG's file stem."""
