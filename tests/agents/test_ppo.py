import json
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch
from flights import fly  # tests/, on sys.path (beside conftest.py)
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

import ascent_gym.envs  # noqa: F401
from ascent_gym.agents.action_hold import DecisionClock, HoldActionEnv, HoldSchedule, hold_seconds
from ascent_gym.agents.ppo import PPOAgent, export_agent
from ascent_gym.agents.residual import ResidualWindowEnv
from ascent_gym.agents.sb3_vec import AscentSB3VecEnv
from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite

torch.set_num_threads(1)


def _vec(n=8, **kw):
    return gym.make_vec(
        "AscentEnv-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        control_interval_s=5.0,
        **kw,
    )


def _export(model, norm, folder, residual_scale=None, **settings):
    """Export the fixture's model with its normalisation statistics (and any agent settings)."""
    return export_agent(
        model,
        folder,
        obs_mean=norm.obs_rms.mean,
        obs_var=norm.obs_rms.var,
        clip_obs=10.0,
        residual_scale=residual_scale,
        **settings,
    )


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    sb = AscentSB3VecEnv(_vec())
    norm = VecNormalize(sb, clip_obs=10.0)
    model = PPO(
        "MlpPolicy",
        norm,
        n_steps=16,
        batch_size=32,
        n_epochs=1,
        seed=0,
        policy_kwargs={"net_arch": [16, 16]},
    )
    model.learn(256)
    folder = tmp_path_factory.mktemp("agent")
    _export(model, norm, folder, record={"timesteps": 256})
    return model, norm, folder


@pytest.mark.filterwarnings("ignore:.*max_episode_steps")  # a short limit on purpose
def test_adapter_resets_finished_envs_in_the_same_step():
    sb = AscentSB3VecEnv(_vec(n=4, max_episode_steps=3))
    sb.seed(5)
    obs = sb.reset()
    for _ in range(3):
        sb.step_async(np.zeros((4, 1), np.float32))
        obs, _, dones, infos = sb.step_wait()
    assert dones.all()
    for i in range(4):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"][7] > 0.0  # time since ignition at the end
        assert obs[i][7] == 0.0  # the returned observation starts the next episode


def test_exported_agent_acts_like_the_sb3_model(trained):
    model, norm, folder = trained
    task = AscentTask.from_options(control_interval_s=5.0)
    agent = PPOAgent(folder, task)

    def compared(obs):
        normed = np.clip((obs - norm.obs_rms.mean) / np.sqrt(norm.obs_rms.var + 1e-8), -10, 10)
        expected, _ = model.predict(normed.astype(np.float32)[None], deterministic=True)
        got = agent(obs)
        assert got == pytest.approx(np.clip(expected[0], -1, 1), abs=1e-6)
        return got

    agent.reset()
    assert fly(task, compared, seed=3, max_steps=5)[2].steps == 5
    assert json.loads((folder / "metadata.json").read_text())["record"]["timesteps"] == 256


def test_residual_agent_acts_only_in_its_window_on_top_of_the_mass_law(trained, tmp_path):
    model, norm, _ = trained
    _export(model, norm, tmp_path, residual_scale=0.02, residual_window_s=20.0)
    task = AscentTask.from_options(control_interval_s=5.0)
    agent, plain = PPOAgent(tmp_path, task), MassLawGuidance(task)
    agent.reset()
    plain.reset()
    seen = {"outside": 0, "inside": 0}

    def compared(obs):
        got, base = agent(obs)[0], plain(obs)[0]
        if plain.time_to_go_s[0] < 20.0:
            normed = np.clip((obs - norm.obs_rms.mean) / np.sqrt(norm.obs_rms.var + 1e-8), -10, 10)
            a, _ = model.predict(normed.astype(np.float32)[None], deterministic=True)
            assert got == pytest.approx(base + 0.02 * np.clip(a[0, 0], -1, 1), abs=1e-6)
            seen["inside"] += 1
        else:
            assert got == base  # exactly the guidance before the window
            seen["outside"] += 1
        return np.array([got], dtype=np.float32)

    assert fly(task, compared, seed=0)[2].termination is not None
    assert seen["outside"] > 50 and 2 <= seen["inside"] <= 6  # 20 s of 5 s intervals


def test_residual_window_env_shows_the_agent_only_its_window():
    env = ResidualWindowEnv(gym.make("AscentEnv-v0"), residual_scale=0.01, window_s=20.0)
    obs, _ = env.reset(seed=3)
    # the first observation is inside the window: late in the burn, guidance t_b < 20 s
    assert env.base.time_to_go_s[0] < 20.0
    assert obs[7] > 0.9  # time since ignition / planned burn
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert 15 <= steps <= 25
    # with a zero residual it is the mass-law's own episode, bit for bit
    suite = Suite(episodes=1, seed=0)
    mass_law = evaluate("mass-law", suite, executor="serial", batched=False).episodes[0]
    again = ResidualWindowEnv(gym.make("AscentEnv-v0"), residual_scale=0.01)
    again.reset(seed=suite.episode_seed(0))
    while True:
        *_, terminated, truncated, info = again.step(np.zeros(1, dtype=np.float32))
        if terminated or truncated:
            break
    assert info["insertion_error_km"] == mass_law["insertion_error_km"]
    with pytest.raises(ValueError, match="finite"):
        again.reset(seed=1)
        again.step(np.array([np.nan], dtype=np.float32))
    # a complex residual used to fly as its real part (the float32 cast drops the imaginary)
    for bad, error in (
        (np.array([0.5 + 0.5j]), TypeError),
        (np.array(["0.5"]), TypeError),
        (np.array([True]), TypeError),
        (np.zeros(2, dtype=np.float32), ValueError),
    ):
        with pytest.raises(error, match="action must"):
            again.step(bad)
    with pytest.raises(ValueError, match="residual_scale"):
        ResidualWindowEnv(gym.make("AscentEnv-v0"), residual_scale=0.0)


class _Exploit:
    def __reduce__(self):
        return (open, ("/tmp/ascent_gym_pwned", "w"))


def test_untrusted_weights_are_never_executed(trained, tmp_path):
    _, _, folder = trained
    (tmp_path / "metadata.json").write_text((folder / "metadata.json").read_text())
    with open(tmp_path / "policy.pt", "wb") as f:
        pickle.dump({"x": _Exploit()}, f)
    env = gym.make("AscentEnv-v0", control_interval_s=5.0)
    with pytest.raises(ValueError, match="not a weights-only tensor file"):
        PPOAgent(tmp_path, env.unwrapped)
    import os

    assert not os.path.exists("/tmp/ascent_gym_pwned")


def test_weights_that_do_not_fit_and_bad_metadata_are_rejected(trained, tmp_path):
    _, _, folder = trained
    meta = json.loads((folder / "metadata.json").read_text())
    meta["architecture"]["net_arch"] = [64, 64]
    (tmp_path / "metadata.json").write_text(json.dumps(meta))
    (tmp_path / "policy.pt").write_bytes((folder / "policy.pt").read_bytes())
    env = gym.make("AscentEnv-v0", control_interval_s=5.0)
    with pytest.raises(ValueError, match="do not fit the architecture"):
        PPOAgent(tmp_path, env.unwrapped)
    (tmp_path / "metadata.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"metadata\.json"):
        PPOAgent(tmp_path, env.unwrapped)


def test_agent_bytes_load_in_memory_as_in_a_worker(trained, tmp_path, monkeypatch):
    """What a worker process gets (``portable``/``materialize``): same actions, no files."""
    from ascent_gym.experiments.evaluation.flights import fly_chunk, materialize, portable

    _, _, folder = trained
    spec = f"ppo:{folder}"
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr("tempfile.tempdir", None)
    suite = Suite(episodes=3, seed=1)
    here = evaluate(spec, suite, executor="serial").episodes
    assert fly_chunk(portable(spec), suite, True, [0, 1, 2]).records == here
    assert list(tmp_path.iterdir()) == []  # no agent copies left anywhere
    env = gym.make("AscentEnv-v0").unwrapped
    files = portable(spec)
    bad = type(files)(files.label, files.metadata_json, b"not a tensor file")
    with pytest.raises(ValueError, match="not a weights-only tensor file"):
        materialize(bad)(env, batched=False)
    with pytest.raises(ValueError, match=r"metadata\.json"):
        materialize(type(files)(files.label, "{not json", files.weights))(env, batched=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo", "ppo-residual"])
def test_shipped_agents_give_the_same_records_in_any_chunking(name):
    """A matrix product's rounding depends on its shape; the agent's fixed network blocks make
    every chunk size, and the single env, give the same records (before: up to 0.2 m apart)."""
    suite = Suite(episodes=7, seed=2)
    whole = evaluate(name, suite, executor="serial").episodes
    for chunk in (1, 3):
        assert evaluate(name, suite, executor="serial", chunk_size=chunk).episodes == whole
    assert evaluate(name, suite, executor="serial", batched=False).episodes == whole


def test_ppo_spec_in_the_protocol(trained):
    _, _, folder = trained
    res = evaluate(f"ppo:{folder}", Suite(episodes=3, seed=1), batched=True)
    assert len(res.episodes) == 3
    with pytest.raises(ValueError, match=r"metadata\.json"):
        evaluate("ppo:/nonexistent/agent", Suite(episodes=1))


def test_held_decisions_agree_between_training_wrapper_and_evaluation(trained, tmp_path):
    model, norm, _ = trained
    _export(model, norm, tmp_path, decision_interval_s=3.0)
    suite = Suite(episodes=2, seed=8)
    evaluated = evaluate(f"ppo:{tmp_path}", suite, executor="serial")  # batched, vector env
    agent = PPOAgent(tmp_path, gym.make("AscentEnv-v0").unwrapped)
    for k in range(2):
        env = HoldActionEnv(gym.make("AscentEnv-v0"), decision_interval_s=3.0)
        obs, _ = env.reset(seed=suite.episode_seed(k))
        decisions = 0
        while True:
            normed = np.clip((obs - agent.mean) / agent.std, -10, 10)
            a, _ = model.predict(normed.astype(np.float32)[None], deterministic=True)
            obs, _, terminated, truncated, info = env.step(np.clip(a[0], -1, 1))
            decisions += 1
            if terminated or truncated:
                break
        # same decisions; the network's float32 matmul may differ in the last bit between a
        # batch of 2 (vector env) and of 1, hence not bit-equal
        assert info["insertion_error_km"] == pytest.approx(
            evaluated.episodes[k]["insertion_error_km"], rel=1e-9
        )
        assert decisions == math.ceil(info["time_s"] / 3.0)
    # between decisions the evaluated agent repeats itself, whatever it observes
    actions = []

    def recorded(obs):
        actions.append(float(agent(obs)[0]))
        return np.array([actions[-1]], dtype=np.float32)

    agent.reset()
    fly(AscentTask.from_options(), recorded, max_steps=7)  # the task the agent was built on
    assert actions[0] == actions[1] == actions[2] and actions[3] == actions[4] == actions[5]
    assert actions[2] != actions[3] != actions[6]
    with pytest.raises(ValueError, match="multiple of the control interval"):
        HoldActionEnv(gym.make("AscentEnv-v0"), decision_interval_s=2.5)


def test_a_finer_end_schedule_agrees_between_wrapper_and_evaluation(trained, tmp_path):
    """5 s decisions, 1 s once the estimated time to go is under 15 s: same in both places."""
    model, norm, _ = trained
    fine = {"fine_interval_s": 1.0, "fine_time_to_go_s": 15.0}
    _export(model, norm, tmp_path, decision_interval_s=5.0, fine_decisions=fine)
    suite = Suite(episodes=1, seed=8)
    evaluated = evaluate(f"ppo:{tmp_path}", suite, executor="serial").episodes[0]
    agent = PPOAgent(tmp_path, gym.make("AscentEnv-v0").unwrapped)
    env = HoldActionEnv(gym.make("AscentEnv-v0"), decision_interval_s=5.0, **fine)
    obs, _ = env.reset(seed=suite.episode_seed(0))
    while True:
        normed = np.clip((obs - agent.mean) / agent.std, -10, 10)
        a, _ = model.predict(normed.astype(np.float32)[None], deterministic=True)
        obs, _, terminated, truncated, info = env.step(np.clip(a[0], -1, 1))
        if terminated or truncated:
            break
    assert info["insertion_error_km"] == pytest.approx(evaluated["insertion_error_km"], rel=1e-9)
    # the schedule itself: time to go = (v_p - v_h) / a from the observation
    codec = env.unwrapped.codec
    vp, m = codec.periapsis_speed_m_s, codec.dry_mass_kg + 0.5 * codec.propellant_mass_kg
    a = codec.nominal_thrust_n / m

    def obs_at(t, time_to_go):
        return codec.encode(codec.periapsis_radius_m, 0.0, vp - a * time_to_go, m, a, 0.0, t)

    schedule = HoldSchedule(5.0, **fine)
    assert hold_seconds(schedule, codec, obs_at(100.0, 40.0))[0] == 5.0
    assert hold_seconds(schedule, codec, obs_at(100.0, 14.0))[0] == 1.0
    clock = DecisionClock(schedule, codec)
    times = np.arange(0.0, 40.0)  # time to go 36 s at t = 0, falling 1 s per s
    due = [t for t in times if clock.due(obs_at(t, 36.0 - t)[None])[0]]
    assert due == [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 26.0, 27.0, 28.0, *range(29, 40)]
    with pytest.raises(ValueError, match="go together"):
        HoldActionEnv(gym.make("AscentEnv-v0"), decision_interval_s=5.0, fine_interval_s=1.0)
