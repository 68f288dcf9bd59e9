"""robot_stack: Bayesian multi-task learning MPC for mobile manipulation."""

__version__ = "0.1.0"
