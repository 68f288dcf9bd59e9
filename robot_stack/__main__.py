"""`python -m robot_stack` is the same as the `robot-stack` command."""

from robot_stack.cli import main

raise SystemExit(main())
