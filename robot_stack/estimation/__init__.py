"""robot_stack.estimation (see DESIGN.md)."""
