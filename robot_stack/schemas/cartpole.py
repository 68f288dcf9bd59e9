"""The cart-pole plant's messages: what it publishes and the command it reads."""

from robot_stack.runtime.messages import Schema

# Noisy encoder readings: y = [cart position (m), pole angle (rad)].
MEASUREMENT = Schema("cartpole/measurement", 1, {"y": (2,)})
# Horizontal force on the cart (N).
FORCE_COMMAND = Schema("cartpole/force_command", 1, {"force": (1,)})
