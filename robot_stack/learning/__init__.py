"""Learned error models (paper Sec. II-A, II-B): features, Bayesian regression,
multi-task / single-task / offset / neural-network training, online Kalman
adaptation, and the saved model artifact."""

from robot_stack.learning.constant_features import ConstantFeatures
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.feature_map import FeatureMap
from robot_stack.learning.kalman_adapter import KalmanAdapter
from robot_stack.learning.mlp_features import MLPFeatures
from robot_stack.learning.multitask import fit_multitask, fit_offset
from robot_stack.learning.nn_training import fit_nn
from robot_stack.learning.singletask import fit_singletask
from robot_stack.learning.task_data import TaskData
from robot_stack.learning.trig_features import TrigFeatures

__all__ = ["ComponentModel", "ConstantFeatures", "ErrorModel", "FeatureMap", "KalmanAdapter", "MLPFeatures",
           "TaskData", "TrigFeatures", "fit_multitask", "fit_nn", "fit_offset", "fit_singletask"]
