"""Benchmarks behind `robot-stack bench NAME`: each prints its figures, its configuration and the machine."""
