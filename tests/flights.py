"""Test helper: one episode of a task flown through the one episode loop.

``fly(task, policy, seed)`` is what ``env.reset(seed=seed)`` and stepping ``policy`` to the end
would give (the env's generator is ``np.random.default_rng(seed)``'s), through
:func:`ascent_gym.envs.task.flight.fly_episode`, the loop the protocol flies.
"""

import numpy as np

from ascent_gym.envs.task.flight import fly_episode


def fly(task, policy, seed=0, *, max_steps=None):
    """Fly episode ``seed`` with ``policy`` (reset first, if it has memory).

    Returns ``(reset info, last info, flight)``.

    The last ``info`` is the env's last step ``info``: the step keys and, for an episode that
    ended, the end-of-episode keys.
    """
    rng = np.random.default_rng(seed)
    episode = task.begin(task.start(rng))
    first = task.reset_info(episode)
    if hasattr(policy, "reset"):
        policy.reset()
    flight = fly_episode(task, episode, policy, rng, max_steps=max_steps)
    last = task.step_info(episode)
    if flight.termination is not None:
        last.update(task.outcome(episode, flight.termination)[1])
    return first, last, flight
