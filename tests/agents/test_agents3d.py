"""The PPO pipeline on the 3-D task: training, export, loading, the residual over UPFG."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

import ascent_gym.envs  # noqa: F401
from ascent_gym.agents.action_hold import YawAuthorityEnv, yaw_authority_action
from ascent_gym.agents.ppo import PPOAgent, export_agent
from ascent_gym.agents.registry import POLICIES, build_policy, shipped_agent
from ascent_gym.agents.residual import ResidualWindowEnv
from ascent_gym.agents.sb3_vec import AscentSB3VecEnv
from ascent_gym.baselines.upfg import UpfgGuidance
from ascent_gym.envs.targeting.dispersions import seeded_generator
from ascent_gym.envs.task.flight import fly_episode
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.envs.task.task3d import Ascent3DTask
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite
from ascent_gym.experiments.training.train import (
    SELECTION_SEED,
    TrainConfig,
    train,
)

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def task3d():
    return Ascent3DTask.from_options(scenario="falcon9-iss")


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    """An untrained 3-D PPO model exported as an agent folder (architecture and spaces only)."""
    env = gym.make("Ascent3DEnv-v0")
    model = PPO("MlpPolicy", env, seed=0, n_steps=8, batch_size=8, device="cpu")
    folder = tmp_path_factory.mktemp("agent3d")
    size = env.observation_space.shape[0]
    export_agent(
        model,
        folder,
        obs_mean=np.zeros(size),
        obs_var=np.ones(size),
        clip_obs=10.0,
        residual_scale=None,
    )
    return folder


def _with_yaw_authority(folder, dest, value):
    """A copy of the agent folder ``folder`` whose metadata gives ``yaw_authority_rad``."""
    dest.mkdir()
    meta = json.loads((folder / "metadata.json").read_text())
    meta["yaw_authority_rad"] = value
    (dest / "metadata.json").write_text(json.dumps(meta))
    (dest / "policy.pt").write_bytes((folder / "policy.pt").read_bytes())
    return dest


def _fly(task, policy, seed=0):
    rng = seeded_generator(seed)
    episode = task.begin(task.start(rng))
    policy.reset()
    flight = fly_episode(task, episode, policy, rng)
    return flight, task.outcome(episode, flight.termination or "truncated")[1]


@pytest.mark.slow
def test_a_3d_agent_flies_the_3d_task_and_refuses_the_planar_one(untrained, task3d):
    meta = json.loads((untrained / "metadata.json").read_text())
    assert meta["architecture"]["observation_size"] == 11
    assert meta["architecture"]["action_size"] == 2
    for batched in (False, True):
        agent = PPOAgent(untrained, task3d, batched=batched)
        obs = task3d.observe(task3d.begin(task3d.start(np.random.default_rng(0))), None)
        action = agent(np.stack([obs, obs]) if batched else obs)
        assert action.shape == ((2, 2) if batched else (2,))
    flight, info = _fly(task3d, PPOAgent(untrained, task3d))
    assert flight.termination is not None and np.isfinite(info["wedge_rad"])
    with pytest.raises(ValueError, match="agent expects 11 observations, the environment gives 8"):
        PPOAgent(untrained, AscentTask.from_options())


def test_a_planar_agent_refuses_the_3d_task(task3d):
    with pytest.raises(ValueError, match="'ppo' flies ascent only, not ascent3d"):
        build_policy("ppo", task3d, batched=True)
    # by its folder, the registry does not know its task: the observation size refuses it
    with pytest.raises(ValueError, match="agent expects 8 observations, the environment gives 11"):
        build_policy(f"ppo:{shipped_agent('ppo-residual')}", task3d, batched=True)


def test_the_3d_agents_are_registered_for_the_3d_task_only(task3d):
    for name in ("ppo-3d", "ppo-residual-3d"):
        entry = POLICIES[name]
        assert entry.kind == "agent" and entry.tasks == ("ascent3d",)
        assert entry.flies(task3d) and not entry.flies(AscentTask.from_options())
        with pytest.raises(ValueError, match="flies ascent3d only, not ascent"):
            build_policy(name, AscentTask.from_options(), batched=True)


def test_the_yaw_authority_maps_the_yaw_output_onto_the_env_action():
    limit = np.radians(20.0)
    action = np.array([[0.5, 1.0], [-0.25, -0.5]], np.float32)
    mapped = yaw_authority_action(action, 0.035, limit)
    np.testing.assert_array_equal(mapped[:, 0], action[:, 0])
    np.testing.assert_allclose(mapped[:, 1] * limit, action[:, 1] * 0.035, rtol=1e-6)
    assert mapped.dtype == np.float32 and action[0, 1] == 1.0  # a new array
    assert yaw_authority_action(action, None, limit) is action  # no key: unchanged
    env = YawAuthorityEnv(gym.make("Ascent3DEnv-v0", yaw_limit_rad=limit), 0.035)
    np.testing.assert_array_equal(env.action(action[0]), mapped[0])
    with pytest.raises(ValueError, match="yaw_authority_rad"):
        YawAuthorityEnv(gym.make("Ascent3DEnv-v0"), 1.0)


def test_an_agent_flies_its_yaw_authority_and_one_without_the_key_is_unchanged(
    untrained, task3d, tmp_path
):
    assert "yaw_authority_rad" not in json.loads((untrained / "metadata.json").read_text())
    rng = np.random.default_rng(1)
    obs = np.stack([task3d.observe(task3d.begin(task3d.start(rng)), None) for _ in range(4)])
    plain = PPOAgent(untrained, task3d, batched=True)
    raw = np.clip(plain._network(np.clip((obs - plain.mean) / plain.std, -10, 10)), -1, 1)
    np.testing.assert_array_equal(plain(obs), raw.astype(np.float32))
    limited = PPOAgent(_with_yaw_authority(untrained, tmp_path / "a", 0.035), task3d, batched=True)
    action = limited(obs)
    np.testing.assert_array_equal(action[:, 0], raw[:, 0].astype(np.float32))
    expected = raw[:, 1] * 0.035 / task3d.config.yaw_limit_rad
    np.testing.assert_allclose(action[:, 1], expected, rtol=1e-6, atol=1e-9)
    for bad, name in ((1.0, "b"), (-0.01, "c"), ("x", "d")):
        with pytest.raises(ValueError, match="yaw_authority_rad"):
            PPOAgent(_with_yaw_authority(untrained, tmp_path / name, bad), task3d)


def test_the_sb3_adapter_takes_pitch_and_yaw_on_the_3d_vector_env():
    venv = gym.make_vec("Ascent3DEnv-v0", num_envs=3, vectorization_mode="vector_entry_point")
    env = AscentSB3VecEnv(venv)
    assert env.observation_space.shape == (11,) and env.action_space.shape == (2,)
    env.seed(0)
    obs = env.reset()
    for _ in range(3):
        obs, rewards, _, _ = env.step(np.zeros((3, 2), np.float32))
    assert obs.shape == (3, 11) and rewards.shape == (3,)


def test_the_3d_residual_env_shows_the_agent_only_upfgs_window():
    env = ResidualWindowEnv(gym.make("Ascent3DEnv-v0"), 0.01, 20.0, base="upfg")
    assert isinstance(env.base, UpfgGuidance)
    env.reset(seed=4)
    assert env.base.time_to_go_s[0] < 20.0
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        steps, done = steps + 1, terminated or truncated
    # a zero residual is UPFG itself, and UPFG's window is about 20 one-second decisions
    assert 15 <= steps <= 25 and info["insertion_error_km"] < 0.1
    with pytest.raises(ValueError, match="shape"):
        env.reset(seed=4)
        env.step(np.zeros(1, np.float32))


@pytest.mark.slow
def test_ppo_3d_trains_exports_and_the_agent_flies(tmp_path, task3d):
    record = train(
        TrainConfig(
            agent="ppo-3d",
            scenario="falcon9-iss",
            timesteps=2048,
            seed=1,
            n_envs=4,
            eval_every=1024,
            eval_episodes=3,
            out=str(tmp_path / "p"),
            overrides={"n_steps": 128, "batch_size": 256},
        )
    )
    assert [p["timesteps"] for p in record["curve"]] == [1024, 2048]
    best = tmp_path / "p" / "best"
    meta = json.loads((best / "metadata.json").read_text())
    assert meta["decision_interval_s"] == 5.0 and meta["architecture"]["action_size"] == 2
    assert meta["yaw_authority_rad"] == 0.035  # the 3-D block's, applied in training too
    flight, _ = _fly(task3d, PPOAgent(best, task3d))
    assert flight.termination is not None
    # the curve point is the agent flown on the selection episodes, through the protocol
    again = evaluate(f"ppo:{best}", Suite("falcon9-iss", 3, SELECTION_SEED)).summary
    medians = [p["insertion_error_median_km"] for p in record["curve"]]
    assert again["insertion_error_km"]["median"] == min(medians)


@pytest.mark.slow
def test_the_3d_residual_agent_starts_from_upfg(tmp_path):
    record = train(
        TrainConfig(
            agent="ppo-residual-3d",
            scenario="falcon9-iss",
            timesteps=256,
            seed=3,
            n_envs=4,
            eval_every=256,
            eval_episodes=3,
            out=str(tmp_path / "r"),
            overrides={"n_steps": 64, "batch_size": 256},
        )
    )
    meta = json.loads((tmp_path / "r" / "best" / "metadata.json").read_text())
    assert meta["residual_base"] == "upfg" and meta["architecture"]["action_size"] == 2
    upfg = evaluate("upfg", Suite("falcon9-iss", 3, SELECTION_SEED)).summary["insertion_error_km"]
    assert record["curve"][0]["insertion_error_median_km"] <= 2.0 * upfg["median"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo-3d", "ppo-residual-3d"])
def test_a_shipped_3d_agent_is_the_one_its_record_selected(name):
    # the record's seeds, curves and per-seed medians agree, the shipped seed is their best,
    # and the agent flies its selection suite to the recorded median (its physics unchanged)
    folder = shipped_agent(name)
    record = json.loads((folder / "metadata.json").read_text())["record"]
    curves = json.loads((folder / "curves.json").read_text())
    selection = record["selection"]
    per_seed = selection["per_seed_median_km"]
    assert sorted(curves) == sorted(per_seed) == sorted(str(k) for k in record["seeds"])
    assert per_seed[str(record["selected_seed"])] == min(per_seed.values())
    assert selection["insertion_error_median_km"] == min(per_seed.values())
    suite = selection["suite"]
    assert suite["seed"] == SELECTION_SEED and suite["dispersions"]
    flown = evaluate(name, Suite(suite["scenario"], suite["episodes"], suite["seed"])).summary
    assert flown["insertion_error_km"]["median"] == selection["insertion_error_median_km"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo-3d", "ppo-residual-3d"])
def test_shipped_3d_agents_give_the_same_records_in_any_chunking(name):
    suite = Suite("falcon9-iss", 5, 2)
    whole = evaluate(name, suite, executor="serial").episodes
    for chunk in (1, 3):
        assert evaluate(name, suite, executor="serial", chunk_size=chunk).episodes == whole
    assert evaluate(name, suite, executor="serial", batched=False).episodes == whole
