"""robot_stack.wbc (see DESIGN.md)."""
