"""envs/task."""
