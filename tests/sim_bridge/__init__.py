"""Plant-side tests: scenes, robot models, tasks, the plant node."""
