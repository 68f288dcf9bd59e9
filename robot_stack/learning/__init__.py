"""Learned error models (paper Sec. II-A, II-B): features, Bayesian regression,
multi-task / single-task / offset / neural-network training, online Kalman
adaptation, and the saved model artifact."""

from robot_stack.learning.constant_features import ConstantFeatures
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.feature_map import FeatureMap
from robot_stack.learning.mlp_features import MLPFeatures
from robot_stack.learning.trig_features import TrigFeatures

__all__ = ["ComponentModel", "ConstantFeatures", "ErrorModel", "FeatureMap", "MLPFeatures", "TrigFeatures"]
