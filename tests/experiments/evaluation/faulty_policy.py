"""A test policy that raises on one episode of the executor tests' suite (workers import it)."""

import numpy as np

from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.baselines.policy import task_of
from ascent_gym.envs.targeting.dispersions import seeded_generator
from ascent_gym.experiments.evaluation.suite import Suite

SUITE = Suite(episodes=12, seed=21)
BAD_INDEX = 5


class FailsOnOneEpisode(MassLawGuidance):
    """The mass-law guidance, except that it raises on episode ``BAD_INDEX`` of ``SUITE``.

    It recognises that episode by its first observation (policies are not told seeds).
    """

    def __init__(self, task, *, batched=False):
        super().__init__(task, batched=batched)
        task = task_of(task)
        rng = seeded_generator(SUITE.episode_seed(BAD_INDEX))
        self.bad_start = task.observe(task.begin(task.start(rng)), rng)

    def __call__(self, observation):
        if np.any(np.all(np.atleast_2d(observation) == self.bad_start, axis=-1)):
            raise RuntimeError("sensor fault")
        return super().__call__(observation)
