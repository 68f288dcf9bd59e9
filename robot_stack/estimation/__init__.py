"""robot_stack.estimation: the robot's state, the object's acceleration and the error measurement.

- `FloatingBaseEstimator`: base position/velocity (Kalman filter, IMU + leg kinematics),
  orientation and angular velocity from the IMU; q, v in Pinocchio's convention.
- `ConstantAccelerationFilter`: (position, velocity, acceleration) Kalman filter per channel.
- `ErrorMeasurement`, `ErrorLog`: y = a_hat - f_n(x, u) samples, as rows of a TaskData.
"""

from robot_stack.estimation.acceleration_filter import AccelerationEstimate, ConstantAccelerationFilter
from robot_stack.estimation.base_estimator import BaseEstimatorSettings, FloatingBaseEstimator
from robot_stack.estimation.error_measurement import ErrorLog, ErrorMeasurement, ErrorSample
from robot_stack.estimation.lowpass import LowPass

__all__ = ["AccelerationEstimate", "BaseEstimatorSettings", "ConstantAccelerationFilter", "ErrorLog",
           "ErrorMeasurement", "ErrorSample", "FloatingBaseEstimator", "LowPass"]
