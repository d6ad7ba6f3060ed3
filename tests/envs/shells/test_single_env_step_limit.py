"""The single env warns, as the vector env does, when its step limit can cut a burn short."""

import warnings

import gymnasium as gym
import pytest
from gymnasium.wrappers import TimeLimit

import ascent_gym.envs  # noqa: F401
from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.envs.shells.ascent import AscentEnv

KW = {"scenario": "centaur-leo185", "control_interval_s": 0.5, "dispersions": False}


def test_gym_make_with_the_registered_limit_warns_at_the_first_reset_and_truncates():
    """centaur-leo185 at 0.5 s: 1500 steps are 750 s; its nominal cutoff is at 751.6 s."""
    env = gym.make("AscentEnv-v0", **KW)
    with pytest.warns(UserWarning, match=r"max_episode_steps = 1500 .* >= 1858"):
        obs, _ = env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=0)  # once per env
    guidance = MassLawGuidance(env.unwrapped)
    guidance.reset()
    for _ in range(1500):
        obs, _, terminated, truncated, info = env.step(guidance(obs))
        if terminated or truncated:
            break
    assert truncated and not terminated  # what the warning was about
    assert info["time_s"] == pytest.approx(750.0)


def test_no_warning_when_the_limit_covers_the_burn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("AscentEnv-v0", max_episode_steps=1858, **KW).reset(seed=0)
        gym.make("AscentEnv-v0").reset(seed=0)  # every preset at its default interval
        gym.make("AscentEnv-v0", max_episode_steps=-1, **KW).reset(seed=0)  # no TimeLimit
        AscentEnv(**KW).reset(seed=0)  # unwrapped: no limit at all


def test_a_time_limit_wrapped_by_hand_is_seen_too():
    env = TimeLimit(AscentEnv(**KW), max_episode_steps=1000)
    with pytest.warns(UserWarning, match="max_episode_steps >= 1858"):
        env.reset(seed=1)


class _Probe(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A registered additional wrapper, the cleaner way to see the step limit (not usable)."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self.limit = env.spec.max_episode_steps


def test_why_the_env_finds_its_time_limit_by_itself():
    """A registered wrapper sees the limit, but the native vector env refuses such an id.

    ``AscentEnv`` looks for its ``TimeLimit`` among the calling frames because gymnasium's
    ``make_vec(..., "vector_entry_point")`` raises for a spec with ``additional_wrappers``. If
    this test fails, gymnasium lifted that restriction and the wrapper can replace the walk.
    """
    from gymnasium.envs.registration import WrapperSpec

    probe = "AscentProbeStepLimit-v0"
    gym.register(
        id=probe,
        entry_point="ascent_gym.envs.shells.ascent:AscentEnv",
        vector_entry_point="ascent_gym.envs.shells.ascent_vector:AscentVectorEnv",
        max_episode_steps=1500,
        additional_wrappers=(WrapperSpec("Probe", f"{__name__}:_Probe", {}),),
    )
    try:
        assert gym.make(probe).limit == 1500
        assert gym.make(probe, max_episode_steps=77).limit == 77
        assert gym.make(probe, max_episode_steps=-1).limit is None
        with pytest.raises(gym.error.Error, match="additional_wrappers"):
            gym.make_vec(probe, num_envs=2, vectorization_mode="vector_entry_point")
    finally:
        del gym.registry[probe]
