"""robot_stack.wbc: the whole-body QP of B1 + Z1 (proxsuite, dense, warm-started).

Public API: `WholeBodyController` (step(t, q, v, plan) -> tau), `WholeBodyPlan`,
`FOOT_NAMES`, `WbcStatus`. See controller.py and plan.py for frames and units.
"""

from robot_stack.wbc.controller import FALLBACK_REASONS, WbcStatus, WbcTimings, WholeBodyController
from robot_stack.wbc.plan import FOOT_NAMES, WholeBodyPlan

__all__ = ["FALLBACK_REASONS", "FOOT_NAMES", "WbcStatus", "WbcTimings", "WholeBodyController", "WholeBodyPlan"]
