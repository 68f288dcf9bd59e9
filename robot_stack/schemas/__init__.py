"""Message schemas shared by the plant (`sim_bridge`) and the controller side, one module per robot.

`b1_z1`, `ballbot`, `cartpole`: what each plant publishes and reads, and the B1 + Z1
controller messages that more than one scenario package speaks. The schemas build on the
robot-agnostic `robot_stack.runtime.messages`; messages private to one process set stay
with its nodes.
"""
