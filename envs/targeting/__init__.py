"""envs/targeting."""
