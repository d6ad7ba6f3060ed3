"""Finite-burn targeting (NASA TM-X-66180) and its Monte Carlo.

Modules: :mod:`~ascent_gym.envs.targeting.constraints` (the constraint catalog and ``W_a``),
:mod:`~ascent_gym.envs.targeting.problem` (burn, settings, problem, result),
:mod:`~ascent_gym.envs.targeting.attitude` (pitch and yaw in the orbit frame),
:mod:`~ascent_gym.envs.targeting.flight` (coast and burn integration),
:mod:`~ascent_gym.envs.targeting.solver` (the MINMAX iteration),
:mod:`~ascent_gym.envs.targeting.dispersions` and :mod:`~ascent_gym.envs.targeting.monte_carlo`.
"""
