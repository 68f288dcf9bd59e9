"""robot_stack.mpc (see DESIGN.md)."""
