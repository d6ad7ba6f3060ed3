import json
from dataclasses import replace

import pytest
import torch

from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite
from ascent_gym.experiments.training.train import (
    SELECTION_SEED,
    TrainConfig,
    agent_settings,
    build_callbacks,
    hold_schedule,
    hyperparameters,
    ship,
    train,
    train_seeds,
)

#: Tiny runs train PPO alone: the plain agent's behaviour-cloning warm start takes a minute.
NO_CLONING = {"behaviour_cloning": None}


def _run(tmp_path, name, agent="ppo", **kwargs):
    config = TrainConfig(
        agent=agent,
        timesteps=kwargs.pop("timesteps", 256),
        seed=3,
        n_envs=4,
        eval_every=kwargs.pop("eval_every", 128),
        eval_episodes=3,
        out=str(tmp_path / name),
        overrides=kwargs.pop("overrides", {"batch_size": 256, **NO_CLONING}),  # 256 | 4 x 128
        **kwargs,
    )
    return train(config)


@pytest.mark.slow
def test_same_seed_same_training_curve(tmp_path):
    a = _run(tmp_path, "a")
    b = _run(tmp_path, "b")
    strip = lambda c: [{k: v for k, v in p.items() if k != "wall_s"} for p in c]  # noqa: E731
    assert strip(a["curve"]) == strip(b["curve"])
    # one PPO rollout is n_steps (128) x 4 envs = 512 decisions: evaluated every 128 (the last
    # evaluation is at the end, not repeated)
    assert [p["timesteps"] for p in a["curve"]] == [128, 256, 384, 512]
    assert a["timesteps"] == 512
    assert json.loads((tmp_path / "a" / "curve.json").read_text())[0]["timesteps"] == 128
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    assert {"package_version", "git_commit"} <= set(run["provenance"])
    # the best agent is an ordinary, safely loadable policy for the protocol
    res = evaluate(f"ppo:{tmp_path / 'a' / 'best'}", Suite(episodes=2, seed=9), batched=True)
    assert len(res.episodes) == 2


@pytest.mark.slow
def test_the_vector_hold_and_dummy_vec_env_train_the_same_curve(tmp_path):
    # the default (the native vector env holding decisions) flies DummyVecEnv's transitions,
    # so the same seed gives the same agent on either path
    fast = _run(tmp_path, "native")
    slow = _run(tmp_path, "dummy", overrides={"batch_size": 256, "vec_env": "dummy", **NO_CLONING})
    strip = lambda c: [{k: v for k, v in p.items() if k != "wall_s"} for p in c]  # noqa: E731
    assert strip(fast["curve"]) == strip(slow["curve"])
    assert fast["hyperparameters"].get("vec_env") is None
    with pytest.raises(ValueError, match="vec_env 'subproc'"):
        agent_settings(TrainConfig(overrides={"vec_env": "subproc"}))


@pytest.mark.slow
def test_residual_agent_starts_from_the_mass_law(tmp_path):
    record = _run(tmp_path, "r", agent="ppo-residual")
    # the untrained residual's deterministic action is near zero: on the same selection
    # episodes it is as good as the mass-law alone, give or take; an agent acting like its
    # exploring policy (a random residual of up to 1.8 deg in the window) is several times worse
    suite = Suite(record["config"]["scenario"], 3, SELECTION_SEED)
    mass_law = evaluate("mass-law", suite, executor="serial").summary["insertion_error_km"]
    assert record["curve"][0]["insertion_error_median_km"] <= 2.0 * mass_law["median"]


def test_hyperparameters_are_plain_rl_zoo_data():
    hp = hyperparameters("ppo")
    assert hp["policy"] == "MlpPolicy" and hp["n_timesteps"] == 4e5 and hp["use_sde"] is True
    assert hp["policy_kwargs"]["net_arch"] == [64, 64]
    with pytest.raises(ValueError, match="unknown agent"):
        hyperparameters("dqn")


SMALL = {"n_steps": 32, "batch_size": 64, "n_epochs": 2, **NO_CLONING}


@pytest.mark.slow
def test_an_interrupted_run_resumes_from_its_checkpoint(tmp_path):
    first = _run(tmp_path, "run", timesteps=128, eval_every=128, overrides=SMALL)
    assert first["timesteps"] == 128
    state = json.loads((tmp_path / "run" / "checkpoint" / "state.json").read_text())
    assert state["timesteps"] == 128
    assert sorted(p.name for p in (tmp_path / "run" / "checkpoint").iterdir()) == [
        "model-128.zip",
        "state.json",
        "vecnormalize-128.pkl",
    ]
    config = TrainConfig(
        agent="ppo",
        timesteps=384,
        seed=3,
        n_envs=4,
        eval_every=128,
        eval_episodes=3,
        out=str(tmp_path / "run"),
        overrides=SMALL,
    )
    resumed = train(config, resume=True)
    assert resumed["timesteps"] == 384
    # the curve goes on from the checkpoint's, and only the newest checkpoint is kept
    assert [p["timesteps"] for p in resumed["curve"]] == [128, 256, 384]
    assert resumed["curve"][0] == first["curve"][0]
    names = sorted(p.name for p in (tmp_path / "run" / "checkpoint").iterdir())
    assert names == ["model-384.zip", "state.json", "vecnormalize-384.pkl"]
    # nothing more to do, a changed run, or no checkpoint at all: a clear error
    with pytest.raises(ValueError, match="already has 384 steps"):
        train(config, resume=True)
    with pytest.raises(ValueError, match="seed was 3"):
        train(TrainConfig(**{**config.__dict__, "seed": 4, "timesteps": 999}), resume=True)
    with pytest.raises(ValueError, match="no readable checkpoint"):
        train(TrainConfig(out=str(tmp_path / "nothing")), resume=True)


def test_exploration_is_annealed_to_its_final_value(tmp_path):
    schedule = [{"ascent_gym.agents.callbacks.ExplorationSchedule": {"final_log_std": -4.0}}]
    overrides = {**SMALL, "callback": schedule, "policy_kwargs": {"log_std_init": -1.0}}
    _run(tmp_path, "anneal", timesteps=512, eval_every=512, overrides=overrides)
    state = torch.load(tmp_path / "anneal" / "last" / "policy.pt", weights_only=True)
    # the last rollout starts 3/4 of the way: log_std = -1 + (-4 + 1) * 0.75, not learned
    assert torch.allclose(state["log_std"], torch.tensor([-3.25]), atol=1e-6)


def test_hyperparameter_files_name_no_code_outside_the_callbacks_module():
    for bad in ("os.system", "ascent_gym.agents.ppo.PPOAgent", {"builtins.eval": {}}):
        with pytest.raises(ValueError, match=r"only classes of ascent_gym\.agents\.callbacks"):
            build_callbacks([bad])
    with pytest.raises(ValueError, match="expected"):
        build_callbacks([{"a": 1, "b": 2}])
    assert build_callbacks(None) == []


def test_overrides_replace_keys_and_merge_policy_kwargs():
    hp = hyperparameters("ppo", {"n_steps": 8, "policy_kwargs": {"log_std_init": -3.0}})
    assert hp["n_steps"] == 8
    assert hp["policy_kwargs"]["log_std_init"] == -3.0
    assert hp["policy_kwargs"]["net_arch"] == [64, 64]
    with pytest.raises(ValueError, match="timesteps must be an integer"):
        TrainConfig(timesteps=0)


def test_env_wrapper_entries_name_only_the_decision_hold():
    hold = {"decision_interval_s": 5.0, "fine_interval_s": 1.0, "fine_time_to_go_s": 20.0}
    assert hyperparameters("ppo")["env_wrapper"] == [
        {"ascent_gym.agents.action_hold.HoldActionEnv": hold}
    ]
    assert hold_schedule(hyperparameters("ppo")["env_wrapper"]) == hold
    assert hold_schedule(None) is None
    for bad in (
        [{"gymnasium.wrappers.RecordVideo": {"video_folder": "/tmp"}}],
        [{"ascent_gym.agents.action_hold.HoldActionEnv": {"evil": 1}}],
        ["ascent_gym.agents.action_hold.HoldActionEnv"],
    ):
        with pytest.raises(ValueError, match="env_wrapper"):
            hold_schedule(bad)


@pytest.mark.slow
def test_seeds_train_in_parallel_and_the_best_is_shipped(tmp_path):
    config = TrainConfig(
        agent="ppo",
        timesteps=128,
        n_envs=4,
        eval_every=128,
        eval_episodes=3,
        out=str(tmp_path / "runs"),
        overrides=SMALL,
    )
    records = train_seeds(config, [0, 1], executor="local", workers=2)
    assert [r["config"]["seed"] for r in records] == [0, 1]
    assert [r["config"]["out"] for r in records] == [
        str(tmp_path / "runs" / "seed-0"),
        str(tmp_path / "runs" / "seed-1"),
    ]
    # each seed equals its own serial run (seeded, one torch thread per process)
    alone = train(replace(config, seed=1, out=str(tmp_path / "alone")))
    strip = lambda c: [{k: v for k, v in p.items() if k != "wall_s"} for p in c]  # noqa: E731
    assert strip(alone["curve"]) == strip(records[1]["curve"])
    dest = tmp_path / "shipped"
    meta = ship(records, dest, command="ascent train ppo --seeds 0-1 --ship", selection_episodes=4)
    assert sorted(p.name for p in dest.iterdir()) == [
        "curves.json",
        "metadata.json",
        "policy.pt",
        "training_curves.png",
    ]
    rec = meta["record"]
    per_seed = rec["selection"]["per_seed_median_km"]
    assert rec["selected_seed"] == min((v, int(k)) for k, v in per_seed.items())[1]
    assert rec["seeds"] == [0, 1] and rec["reward_revision"] == 2
    assert rec["command"].startswith("ascent train ppo")
    assert {"git_commit", "package_version"} <= set(rec["provenance"])
    assert json.loads((dest / "metadata.json").read_text()) == meta
    # the shipped agent is an ordinary agent for the protocol, with its decision hold
    res = evaluate(f"ppo:{dest}", Suite(episodes=2, seed=9))
    assert len(res.episodes) == 2 and meta["decision_interval_s"] == 5.0


def test_tensorboard_without_the_package_is_a_clear_error(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "tensorboard", None)
    with pytest.raises(ValueError, match="pip install tensorboard"):
        train(TrainConfig(out=str(tmp_path / "tb"), tensorboard=str(tmp_path / "logs")))


@pytest.mark.slow
def test_frozen_normalisation_keeps_the_statistics_it_froze(tmp_path):
    freeze = [{"ascent_gym.agents.callbacks.FreezeNormalization": {"at_fraction": 0.0}}]

    def stats(name, steps, callback):
        overrides = {**SMALL, "callback": callback} if callback else SMALL
        _run(tmp_path, name, timesteps=steps, eval_every=steps, overrides=overrides)
        return json.loads((tmp_path / name / "last" / "metadata.json").read_text())["normalization"]

    # frozen from the first rollout (only the reset before training moved them): more training
    # leaves them as they were; without the callback they keep moving
    assert stats("f1", 128, freeze) == stats("f2", 256, freeze)
    assert stats("m1", 128, None) != stats("m2", 256, None)
