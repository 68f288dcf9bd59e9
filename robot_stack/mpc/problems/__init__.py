"""Test and benchmark OCPs built from configs/mpc/*.toml, with their true plants for closed-loop runs."""
