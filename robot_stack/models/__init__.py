"""robot_stack.models (see DESIGN.md): controller-side robot models.

`robot(name)` gives the Pinocchio model of "b1_z1" or "ballbot" (robots.py); the
MuJoCo <-> Pinocchio conventions live in state_conversion.py.
"""

from robot_stack.models.robots import robot

__all__ = ["robot"]
