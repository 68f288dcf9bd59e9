"""Code-generated multiple-shooting SQP with real-time iteration and a learned error model.

    ocp = Ocp("load", state_names, input_names)        # declarative OCP (ocp.py)
    k = ocp.add_error_model(error_model, target_states=["vz"])
    solver = RTISolver(ocp, SolverOptions.from_config(cfg.table("solver")))
    solver.set_parameter("K", k_values)                 # never recompiles
    plan = solver.step(x0)                              # prepare + feedback; plan.u0, plan.status

See rti_solver.py for the phases, transcription.py for the QP layout, codegen.py for
the compile cache.
"""

from robot_stack.codegen import CodegenOptions, CompilerNotFoundError
from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.rti_solver import Plan, RTISolver
from robot_stack.mpc.solver_options import SolverOptions

__all__ = ["CodegenOptions", "CompilerNotFoundError", "Ocp", "Plan", "RTISolver", "SolverOptions"]
