"""The runtime demo's controller side for the MuJoCo cart-pole: estimator, planner (LQR with the
MPC's plan interface) and a 400 Hz proxsuite tracking QP. A robot scenario replaces these
nodes through its launch config."""
