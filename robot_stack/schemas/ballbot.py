"""Ballbot messages: the plant's sensors and its torque command."""

from robot_stack.runtime.messages import Schema

# Plant -> controllers: noisy IMU, encoders and ball odometry, the applied torque and its
# running integral [N m s] since the start (a slower subscriber gets the mean torque between
# two of its readings), and, for evaluation and ground-truth-state controllers, the true
# Pinocchio state.
BALLBOT_SENSORS = Schema("ballbot/sensors", 1, {
    "imu_quat_wxyz": (4,), "imu_gyro_body": (3,), "joint_q": (3,), "joint_v": (3,), "ball_xy": (2,),
    "ball_vel_xy": (2,), "tau_applied": (6,), "tau_integral": (6,), "q_pin": (8,), "v_pin": (8,)})
# Controllers -> plant: the ball's and the arm's motor torques [N m], plant input order.
BALLBOT_TAU = Schema("ballbot/tau", 1, {"tau": (6,)})
