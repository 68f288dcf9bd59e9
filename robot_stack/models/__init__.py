"""robot_stack.models (see DESIGN.md)."""
