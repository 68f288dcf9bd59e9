"""The plant side: MuJoCo scenes, tasks, disturbances, sensor noise, the plant node."""
