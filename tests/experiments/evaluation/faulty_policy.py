"""A test policy that raises on one episode of the executor tests' suite (workers import it)."""

from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.experiments.evaluation.suite import Suite

SUITE = Suite(episodes=12, seed=21)
BAD_INDEX = 5


class FailsOnOneEpisode(MassLawGuidance):
    """The mass-law guidance, except that it raises on episode ``BAD_INDEX`` of ``SUITE``."""

    def reset(self, seed=None):
        super().reset(seed)
        self.seed = seed

    def __call__(self, observation):
        if self.seed == SUITE.episode_seed(BAD_INDEX):
            raise RuntimeError("sensor fault")
        return super().__call__(observation)
