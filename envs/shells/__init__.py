"""envs/shells."""
