"""B1 + Z1 messages: the plant's sensors and torque command, the estimate and the MPC's plan."""

from robot_stack.runtime.messages import ANY, Schema

N_JOINTS = 19  # actuated joints: 12 legs + 6 arm + gripper, the Pinocchio model's order

# Plant -> controllers: noisy IMU, encoders and object readings (`object_q`, `object_v`: the
# load's CoM position / velocity (3,) or the door's hinge angle / rate (1,); empty without an
# object) and, for evaluation and ground-truth-state controllers, the true Pinocchio state,
# the true object state and the task's disturbance values.
B1Z1_SENSORS = Schema("b1_z1/sensors", 1, {
    "imu_quat_wxyz": (4,), "imu_gyro_body": (3,), "imu_accel_body": (3,), "joint_q": (N_JOINTS,),
    "joint_v": (N_JOINTS,), "object_q": (ANY,), "object_v": (ANY,),
    "q_pin": (26,), "v_pin": (25,), "object_q_true": (ANY,), "object_v_true": (ANY,), "disturbance": (ANY,)},
    finite=("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v", "object_q", "object_v",
            "q_pin", "v_pin"))
# Controllers -> plant: joint torques [N m].
B1Z1_TAU = Schema("b1_z1/tau", 1, {"tau": (N_JOINTS,)}, finite=("tau",))
# Estimator -> MPC and WBC: the Pinocchio state, the object's state and acceleration, and the
# latest error measurement (inputs z, error y) for the error model's adaptation.
B1Z1_ESTIMATE = Schema("b1_z1/estimate", 1, {
    "q": (26,), "v": (25,), "object_q": (ANY,), "object_v": (ANY,), "object_acc": (ANY,),
    "error_z": (ANY,), "error_y": (ANY,)},
    finite=("q", "v", "object_q", "object_v"))
# MPC -> WBC and estimator: knots x (N+1, nx) and u (N, nu) every dt seconds from t0 (the stamp
# of the state it started from), the error model's coefficients K the plan was made with, and
# while walking each foot's foothold of its current or next swing (12,) m world (empty standing).
OBJECT_PLAN = Schema("b1_z1/plan", 2, {"t0": (1,), "dt": (1,), "x": (ANY, ANY), "u": (ANY, ANY), "k": (ANY,),
                                       "footholds": (ANY,)},
    finite=("t0", "dt", "x", "u", "k", "footholds"))
