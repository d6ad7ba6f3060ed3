"""Training PPO agents (``ascent train ppo``), readable top to bottom.

1. Hyperparameters from ``agents/hyperparams/ppo.yml`` (RL Zoo format, ``yaml.safe_load``).
2. The native vector env through :class:`~ascent_gym.agents.sb3_vec.AscentSB3VecEnv`, with
   ``VecNormalize`` (observations and returns), optionally as a residual on the mass-law.
3. stable-baselines3 PPO, seeded; torch on one thread, so the same seed and hardware give the
   same training curve.
4. Periodic evaluation through the evaluation protocol (insertion error, on a suite seeded apart
   from the leaderboard's), the best agent exported safely (``agents/ppo.py``) and the curve
   written to ``curve.json``; a run directory holds the resolved config, seed, package version
   and git commit.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

HYPERPARAMS = Path(__file__).resolve().parents[1] / "agents" / "hyperparams" / "ppo.yml"
#: Evaluation suite seed for checkpoint selection, apart from the leaderboard's seed 0.
SELECTION_SEED = 1_000_003


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    agent: str = "ppo"
    scenario: str = "falcon9-leo200"
    timesteps: int = 100_000
    seed: int = 0
    n_envs: int | None = None
    eval_every: int = 50_000
    eval_episodes: int = 50
    out: str = "runs/ppo"


def hyperparameters(agent: str) -> dict[str, Any]:
    """The YAML block of ``agent`` (``ppo``: the env-id block; ``ppo-residual``)."""
    key = {"ppo": "AscentEnv-v0", "ppo-residual": "ascent-gym-residual"}.get(agent)
    if key is None:
        raise ValueError(f"unknown agent {agent!r}; agents: ['ppo', 'ppo-residual']")
    with open(HYPERPARAMS, encoding="utf-8") as handle:
        return dict(yaml.safe_load(handle)[key])


def _schedule(value: Any) -> Any:
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress: progress * start
    return float(value)


def train(config: TrainConfig) -> dict[str, Any]:
    """Run PPO training; return the run record (also written to the run directory)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
    from ascent_gym.agents.ppo import export_agent
    from ascent_gym.agents.sb3_vec import AscentSB3VecEnv
    from ascent_gym.baselines.mass_law import MassLawGuidance
    from ascent_gym.envs.codec import OBSERVATION_BOUND
    from ascent_gym.experiments.atomic import write_json_atomic
    from ascent_gym.experiments.protocol import Suite, evaluate
    from ascent_gym.experiments.results_files import provenance

    torch.set_num_threads(1)
    hp = hyperparameters(config.agent)
    n_envs = config.n_envs or int(hp.pop("n_envs"))
    hp.pop("n_envs", None)
    hp.pop("n_timesteps", None)
    residual = hp.pop("residual_scale", None)
    normalize = hp.pop("normalize", True)
    venv = gym.make_vec(
        "AscentEnv-v0",
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        scenario=config.scenario,
    )
    base = MassLawGuidance(venv, batched=True) if residual is not None else None
    sb3_env = AscentSB3VecEnv(venv, base_policy=base, residual_scale=residual or 1.0)
    sb3_env.seed(config.seed)
    env = VecNormalize(
        sb3_env, norm_obs=normalize, norm_reward=normalize, clip_obs=10.0, gamma=float(hp["gamma"])
    )
    model = PPO(
        hp.pop("policy"),
        env,
        seed=config.seed,
        verbose=0,
        learning_rate=_schedule(hp.pop("learning_rate")),
        clip_range=_schedule(hp.pop("clip_range")),
        **hp,
    )
    out = Path(config.out)
    curve: list[dict[str, float]] = []
    best = {"median_km": float("inf")}
    started = time.perf_counter()

    def export(folder: Path, record: dict[str, Any] | None = None) -> None:
        # Without observation normalisation the agent saw raw observations: identity stats.
        mean = env.obs_rms.mean if normalize else np.zeros_like(env.obs_rms.mean)
        var = env.obs_rms.var if normalize else np.ones_like(env.obs_rms.var) - 1e-8
        export_agent(
            model,
            folder,
            obs_mean=mean,
            obs_var=var,
            clip_obs=10.0 if normalize else OBSERVATION_BOUND,  # VecNormalize clips only then
            residual_scale=residual,
            record=record,
        )

    def checkpoint(step: int) -> None:
        export(out / "last")
        suite = Suite(config.scenario, config.eval_episodes, SELECTION_SEED)
        summary = evaluate(f"ppo:{out / 'last'}", suite, batched=True).summary
        median = summary["insertion_error_km"]["median"]
        curve.append(
            {
                "timesteps": step,
                "insertion_error_median_km": median,
                "success_rate": summary["success_rate"],
                "wall_s": time.perf_counter() - started,
            }
        )
        if median < best["median_km"]:
            best["median_km"] = median
            export(out / "best", {"timesteps": step, "config": asdict(config)})
        write_json_atomic(out / "curve.json", curve)

    class Periodic(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps // config.eval_every > (self.num_timesteps - n_envs) // (
                config.eval_every
            ):
                checkpoint(self.num_timesteps)
            return True

    model.learn(config.timesteps, callback=Periodic())
    checkpoint(model.num_timesteps)
    record = {
        "config": asdict(config),
        "hyperparameters": hyperparameters(config.agent),
        "timesteps": model.num_timesteps,
        "wall_s": time.perf_counter() - started,
        "best_insertion_error_median_km": best["median_km"],
        "curve": curve,
        "provenance": provenance(),
    }
    write_json_atomic(out / "run.json", record)
    return record
