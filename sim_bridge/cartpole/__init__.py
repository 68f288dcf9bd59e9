"""The runtime demo's plant: a MuJoCo cart-pole built in code (mjSpec) from configs/cartpole.toml."""
