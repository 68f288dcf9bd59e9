"""Messages between the demo's controller nodes (the plant's own are in robot_stack.schemas.cartpole)."""

from robot_stack.runtime.messages import ANY, Schema

# Estimated state x_hat = [x, theta, xdot, thetadot] (m, rad, m/s, rad/s).
STATE_ESTIMATE = Schema("cartpole/state_estimate", 1, {"x_hat": (4,)})
# A plan: knots x_ref (N+1, 4) and u_ref (N, 1) every dt seconds from t0 (set clock, s), and the
# feedback gain K (1, 4) the tracker applies around it (u = u_ref - K (x - x_ref)).
PLAN = Schema("cartpole/plan", 1, {"t0": (1,), "dt": (1,), "x_ref": (ANY, 4), "u_ref": (ANY, 1), "K": (1, 4)})
