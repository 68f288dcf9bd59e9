"""robot_stack.runtime (see DESIGN.md)."""
