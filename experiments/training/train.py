"""Training PPO agents (``ascent train ppo``), readable top to bottom.

1. Hyperparameters from ``agents/hyperparams/ppo.yml`` (RL Zoo format, ``yaml.safe_load``),
   optionally overridden per run (``TrainConfig.overrides``, e.g. by a sweep).
2. The native vector env through :class:`~ascent_gym.agents.sb3_vec.AscentSB3VecEnv`, with
   ``VecNormalize`` (observations and returns); for the residual agent, SB3's ``DummyVecEnv``
   over :class:`~ascent_gym.agents.residual.ResidualWindowEnv` (it acts only in the mass-law's
   terminal window, so one SB3 step is one decision that matters).
3. stable-baselines3 PPO, seeded; torch on one thread unless told otherwise
   (:mod:`ascent_gym.experiments.training.threads`, ``--torch-threads``), so the same seed and
   hardware
   give the same training curve. The YAML's ``callback:`` entries (RL Zoo format) are
   instantiated, but only from :mod:`ascent_gym.agents.callbacks`: a hyperparameter file names
   no other code.
4. Every ``eval_every`` steps: evaluation through the evaluation protocol (insertion error, on a
   suite seeded apart from the leaderboard's), the best agent exported safely
   (``agents/ppo.py``), the curve written to ``curve.json``, and a checkpoint (SB3 model,
   ``VecNormalize`` statistics, curve and best-so-far) written so that an interrupted run
   resumes from it (``resume=True``). The run directory holds the resolved config, seed,
   package version and git commit.

A resumed run continues the model, optimizer, normalisation statistics and schedules from the
checkpoint, but not the environments' random streams nor the episodes in flight, so its curve
is not bit-identical to an uninterrupted run's. Checkpoints are the user's own files and are
loaded with SB3's ``load`` (which unpickles); agents for evaluation are never loaded that way.
"""

from __future__ import annotations

import importlib
import io
import json
import math
import os
import pickle
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import ascent_gym.agents

HYPERPARAMS = Path(ascent_gym.agents.__file__).resolve().parent / "hyperparams" / "ppo.yml"
#: Evaluation suite seed for checkpoint selection, apart from the leaderboard's seed 0.
SELECTION_SEED = 1_000_003
CALLBACK_MODULE = "ascent_gym.agents.callbacks"
AGENT_KEYS = {"ppo": "AscentEnv-v0", "ppo-residual": "ascent-gym-residual"}
CHECKPOINT = "checkpoint"
HOLD_WRAPPER = "ascent_gym.agents.action_hold.HoldActionEnv"


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    ``overrides`` replaces top-level hyperparameters of the YAML block (``policy_kwargs`` is
    merged key by key).
    """

    agent: str = "ppo"
    scenario: str = "falcon9-leo200"
    timesteps: int = 100_000
    seed: int = 0
    n_envs: int | None = None
    eval_every: int = 50_000
    eval_episodes: int = 50
    out: str = "runs/ppo"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    tensorboard: str | None = None

    def __post_init__(self) -> None:
        if self.agent not in AGENT_KEYS:
            raise ValueError(f"unknown agent {self.agent!r}; agents: {sorted(AGENT_KEYS)}")
        for name in ("timesteps", "eval_every", "eval_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.n_envs is not None and (not isinstance(self.n_envs, int) or self.n_envs < 1):
            raise ValueError(f"n_envs must be an integer >= 1, got {self.n_envs!r}")


def hyperparameters(agent: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The YAML block of ``agent`` (``ppo``: the env-id block; ``ppo-residual``), overridden."""
    key = AGENT_KEYS.get(agent)
    if key is None:
        raise ValueError(f"unknown agent {agent!r}; agents: {sorted(AGENT_KEYS)}")
    with open(HYPERPARAMS, encoding="utf-8") as handle:
        hp = dict(yaml.safe_load(handle)[key])
    for name, value in (overrides or {}).items():
        if name == "policy_kwargs":
            hp["policy_kwargs"] = {**hp.get("policy_kwargs", {}), **value}
        else:
            hp[name] = value
    return hp


def _schedule(value: Any) -> Any:
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress: progress * start
    return float(value)


def build_callbacks(entries: Any) -> list[Any]:
    """Instantiate RL-Zoo-format ``callback:`` entries, from :data:`CALLBACK_MODULE` only.

    Raises
    ------
    ValueError
        For an entry naming a class outside that module, or a malformed entry.
    """
    if entries is None:
        return []
    if isinstance(entries, str | dict):
        entries = [entries]
    module = importlib.import_module(CALLBACK_MODULE)
    built = []
    for entry in entries:
        if isinstance(entry, str):
            path, kwargs = entry, {}
        elif isinstance(entry, dict) and len(entry) == 1:
            path, kwargs = next(iter(entry.items()))
        else:
            raise ValueError(f"callback entry {entry!r}: expected 'path' or {{path: kwargs}}")
        prefix, _, name = str(path).rpartition(".")
        if prefix != CALLBACK_MODULE or not hasattr(module, name) or name.startswith("_"):
            raise ValueError(f"callback {path!r}: only classes of {CALLBACK_MODULE} may be named")
        built.append(getattr(module, name)(**(kwargs or {})))
    return built


def hold_schedule(entries: Any) -> dict[str, float] | None:
    """The RL-Zoo ``env_wrapper:`` entry's decision schedule (``HoldActionEnv`` only), if any.

    Returns the wrapper's keyword arguments (``decision_interval_s`` and optionally
    ``fine_interval_s``, ``fine_time_to_go_s``).

    Raises
    ------
    ValueError
        For any other wrapper or argument: a hyperparameter file names no other code.
    """
    if entries is None:
        return None
    if isinstance(entries, dict | str):
        entries = [entries]
    if len(entries) != 1 or not isinstance(entries[0], dict) or len(entries[0]) != 1:
        raise ValueError(f"env_wrapper {entries!r}: expected one {{{HOLD_WRAPPER}: {{...}}}}")
    path, kwargs = next(iter(entries[0].items()))
    allowed = {"decision_interval_s", "fine_interval_s", "fine_time_to_go_s"}
    kwargs = dict(kwargs or {})
    if path != HOLD_WRAPPER or "decision_interval_s" not in kwargs or set(kwargs) - allowed:
        raise ValueError(
            f"env_wrapper {path!r}: only {HOLD_WRAPPER}(decision_interval_s=..., "
            "[fine_interval_s=..., fine_time_to_go_s=...])"
        )
    return {k: float(v) for k, v in kwargs.items()}


def _check_resumable(out: Path, config: TrainConfig) -> dict[str, Any]:
    state_path = out / CHECKPOINT / "state.json"
    try:
        state = json.loads(state_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot resume: no readable checkpoint in {out} ({err})") from None
    saved = dict(state["config"])
    now = asdict(config)
    for key in ("agent", "scenario", "seed", "n_envs", "overrides"):
        if saved.get(key) != json.loads(json.dumps(now[key])):
            raise ValueError(f"cannot resume {out}: {key} was {saved.get(key)!r}, now {now[key]!r}")
    if state["timesteps"] >= config.timesteps:
        raise ValueError(
            f"cannot resume {out}: it already has {state['timesteps']} steps; "
            f"ask for more than that with --timesteps"
        )
    return state


def train(
    config: TrainConfig,
    *,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
    report: Callable[[dict[str, Any], Path], None] | None = None,
) -> dict[str, Any]:
    """Run PPO training; return the run record (also written to ``run.json``).

    Parameters
    ----------
    resume : bool
        Continue the run in ``config.out`` from its last checkpoint, up to ``config.timesteps``.
    progress : callable, optional
        Called as ``progress(steps_done, steps_total)`` after each rollout.
    report : callable, optional
        Called as ``report(curve_point, agent_folder)`` after each evaluation, with the folder
        of the agent just evaluated (how a Ray Tune trial reports and checkpoints).
    """
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
    from ascent_gym.agents.ppo import export_agent
    from ascent_gym.agents.sb3_vec import AscentSB3VecEnv
    from ascent_gym.envs.task.codec import OBSERVATION_BOUND
    from ascent_gym.envs.task.files import write_bytes_atomic, write_json_atomic
    from ascent_gym.experiments.evaluation.protocol import evaluate
    from ascent_gym.experiments.evaluation.results_files import provenance
    from ascent_gym.experiments.evaluation.suite import Suite
    from ascent_gym.experiments.training.threads import set_torch_threads

    if config.tensorboard is not None:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            raise ValueError(
                "--tensorboard needs the tensorboard package (pip install tensorboard)"
            ) from None
    out = Path(config.out)
    state = _check_resumable(out, config) if resume else None
    started_provenance = provenance()  # the code this run starts with (HEAD may move later)
    threads = set_torch_threads()  # one unless told otherwise (experiments.threads)
    hp = hyperparameters(config.agent, config.overrides)
    n_envs = config.n_envs or int(hp["n_envs"])
    for key in ("n_envs", "n_timesteps"):
        hp.pop(key, None)
    residual = hp.pop("residual_scale", None)
    normalize = bool(hp.pop("normalize", True))
    callbacks = build_callbacks(hp.pop("callback", None))
    window = hp.pop("residual_window_s", None)
    schedule = hold_schedule(hp.pop("env_wrapper", None))
    decision = None if schedule is None else schedule["decision_interval_s"]
    fine = (
        None
        if schedule is None
        else {k: v for k, v in schedule.items() if k != "decision_interval_s"}
    )
    if decision is not None and residual is not None:
        raise ValueError("decision_interval_s is for the plain agent, not the residual one")
    if residual is not None and window is None:
        from ascent_gym.agents.residual import DEFAULT_WINDOW_S

        window = DEFAULT_WINDOW_S
    if decision is not None:
        # Decisions held over decision_interval_s (agents/action_hold.py): single envs.
        from stable_baselines3.common.vec_env import DummyVecEnv

        from ascent_gym.agents.action_hold import HoldActionEnv

        def make_held() -> Any:
            return HoldActionEnv(gym.make("AscentEnv-v0", scenario=config.scenario), **schedule)

        sb3_env: Any = DummyVecEnv([make_held] * n_envs)
    elif residual is None:
        venv = gym.make_vec(
            "AscentEnv-v0",
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            scenario=config.scenario,
        )
        sb3_env = AscentSB3VecEnv(venv)
    else:
        # The residual agent acts in the guidance's terminal window only: single envs that
        # fly the guidance alone up to it (agents/residual.py), one SB3 step per decision.
        from stable_baselines3.common.vec_env import DummyVecEnv

        from ascent_gym.agents.residual import ResidualWindowEnv

        def make_env() -> Any:
            return ResidualWindowEnv(
                gym.make("AscentEnv-v0", scenario=config.scenario), residual, window
            )

        sb3_env = DummyVecEnv([make_env] * n_envs)
    sb3_env.seed(config.seed)
    checkpoint_dir = out / CHECKPOINT
    if state is not None:
        env = VecNormalize.load(str(checkpoint_dir / state["vecnormalize"]), sb3_env)
        model = PPO.load(
            checkpoint_dir / state["model"],
            env=env,
            tensorboard_log=config.tensorboard,
            custom_objects={
                "learning_rate": _schedule(hp["learning_rate"]),
                "lr_schedule": _schedule(hp["learning_rate"]),
                "clip_range": _schedule(hp["clip_range"]),
            },
        )
        curve: list[dict[str, float]] = list(state["curve"])
        best = {"median_km": float(state["best_median_km"])}
        elapsed = float(state["wall_s"])
    else:
        env = VecNormalize(
            sb3_env,
            norm_obs=normalize,
            norm_reward=normalize,
            clip_obs=10.0,
            gamma=float(hp["gamma"]),
        )
        model = PPO(
            hp.pop("policy"),
            env,
            seed=config.seed,
            verbose=0,
            learning_rate=_schedule(hp.pop("learning_rate")),
            clip_range=_schedule(hp.pop("clip_range")),
            tensorboard_log=config.tensorboard,
            **hp,
        )
        curve = []
        best = {"median_km": math.inf}
        elapsed = 0.0
    write_json_atomic(
        out / "config.json",
        {
            "config": asdict(config),
            "hyperparameters": hyperparameters(config.agent, config.overrides),
        },
    )
    started = time.perf_counter() - elapsed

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
            residual_window_s=window,
            decision_interval_s=decision,
            fine_decisions=fine or None,
            record=record,
        )

    def save_checkpoint(step: int) -> None:
        # Files named by step, then state.json (the commit point) names them: an interruption
        # anywhere leaves the previous checkpoint whole.
        model_name, norm_name = f"model-{step}.zip", f"vecnormalize-{step}.pkl"
        buffer = io.BytesIO()
        model.save(buffer)
        write_bytes_atomic(checkpoint_dir / model_name, buffer.getvalue())
        # VecNormalize.save is pickle.dump(self) (its __getstate__ drops the wrapped env).
        write_bytes_atomic(checkpoint_dir / norm_name, pickle.dumps(env))
        write_json_atomic(
            checkpoint_dir / "state.json",
            {
                "config": asdict(config),
                "timesteps": step,
                "model": model_name,
                "vecnormalize": norm_name,
                "curve": curve,
                "best_median_km": best["median_km"] if math.isfinite(best["median_km"]) else 1e300,
                "wall_s": time.perf_counter() - started,
            },
        )
        for old in checkpoint_dir.glob("*-*.*"):
            if old.name not in (model_name, norm_name):
                old.unlink()

    def checkpoint(step: int) -> None:
        export(out / "last")
        suite = Suite(config.scenario, config.eval_episodes, SELECTION_SEED)
        summary = evaluate(f"ppo:{out / 'last'}", suite, executor="serial").summary
        median = summary["insertion_error_km"]["median"]
        curve.append(
            {
                "timesteps": step,
                # the exploring policy's episodes since the previous evaluation
                "training_insertion_error_median_km": float(np.median(rollout_errors))
                if rollout_errors
                else None,
                "insertion_error_median_km": median,
                "insertion_error_p95_km": summary["insertion_error_km"]["p95"],
                "success_rate": summary["success_rate"],
                "wall_s": time.perf_counter() - started,
            }
        )
        rollout_errors.clear()
        model.logger.record("eval/insertion_error_median_km", median)
        model.logger.record("eval/success_rate", summary["success_rate"])
        if median < best["median_km"]:
            best["median_km"] = median
            export(out / "best", {"timesteps": step, "config": asdict(config)})
        write_json_atomic(out / "curve.json", curve)
        save_checkpoint(step)
        if report is not None:
            report(curve[-1], out / "last")

    rollout_errors: list[float] = []

    class Periodic(BaseCallback):
        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done and "insertion_error_km" in info:
                    rollout_errors.append(float(info["insertion_error_km"]))
            if self.num_timesteps // config.eval_every > (self.num_timesteps - n_envs) // (
                config.eval_every
            ):
                checkpoint(self.num_timesteps)
            return True

        def _on_rollout_end(self) -> None:
            if progress is not None:
                progress(min(self.num_timesteps, config.timesteps), config.timesteps)

    remaining = config.timesteps - (state["timesteps"] if state else 0)
    model.learn(
        remaining,
        callback=[*callbacks, Periodic()],
        reset_num_timesteps=state is None,
        tb_log_name=config.agent,
    )
    if not curve or curve[-1]["timesteps"] != model.num_timesteps:
        checkpoint(model.num_timesteps)
    record = {
        "config": asdict(config),
        "hyperparameters": hyperparameters(config.agent, config.overrides),
        "timesteps": model.num_timesteps,
        "wall_s": time.perf_counter() - started,
        "decisions_per_s": model.num_timesteps / (time.perf_counter() - started),
        "best_insertion_error_median_km": best["median_km"],
        "torch_threads": threads,
        "curve": curve,
        "provenance": started_provenance,
    }
    write_json_atomic(out / "run.json", record)
    return record


def _train_seed_chunk(config: TrainConfig, resume: bool, seeds: list[int]) -> list[dict[str, Any]]:
    return [
        train(replace(config, seed=k, out=str(Path(config.out) / f"seed-{k}")), resume=resume)
        for k in seeds
    ]


def train_seeds(
    config: TrainConfig,
    seeds: list[int],
    *,
    resume: bool = False,
    executor: str = "local",
    address: str | None = None,
    workers: int | None = None,
) -> list[dict[str, Any]]:
    """Train ``config`` once per seed, in ``config.out/seed-K``; the run records, in seed order.

    Seeds train in parallel on ``executor`` (:mod:`ascent_gym.experiments.evaluation.executors`).

    Raises
    ------
    RuntimeError
        Naming the seed whose training raised (the other seeds' runs are kept on disk).
    """
    from ascent_gym.experiments.evaluation.executors import ChunkFailure, map_chunks

    outcomes = map_chunks(
        _train_seed_chunk,
        (config, resume),
        [[k] for k in seeds],
        executor=executor,
        address=address,
        workers=workers,
    )
    records = []
    for seed, outcome in zip(seeds, outcomes, strict=True):
        if isinstance(outcome, ChunkFailure):
            raise RuntimeError(f"training seed {seed} failed: {outcome.error}")
        records += outcome
    return records


def ship(
    records: list[dict[str, Any]],
    destination: str | Path,
    *,
    command: str,
    selection_episodes: int = 200,
) -> dict[str, Any]:
    """Pick the best seed on the selection suite and write it to ``destination``.

    Every seed's best checkpoint flies the same ``selection_episodes`` episodes of the
    selection suite (seed :data:`SELECTION_SEED`, apart from the leaderboard's); the lowest
    median insertion error is shipped: ``policy.pt``, ``metadata.json`` (its record: command,
    seeds, budget, wall time, selected seed, selection summary, provenance),
    ``curves.json`` (every seed's curve) and ``training_curves.png``. Each file is written
    atomically, ``metadata.json`` last.
    """
    from ascent_gym.envs.task.files import write_bytes_atomic, write_json_atomic
    from ascent_gym.envs.task.reward import REWARD_REVISION
    from ascent_gym.experiments.evaluation.protocol import evaluate
    from ascent_gym.experiments.evaluation.results_files import provenance
    from ascent_gym.experiments.evaluation.suite import Suite
    from ascent_gym.experiments.reports.plots import plot_training_curves

    if not records:
        raise ValueError("ship needs at least one trained run")
    scenario = records[0]["config"]["scenario"]
    suite = Suite(scenario, selection_episodes, SELECTION_SEED)
    scored = []
    for rec in records:
        folder = Path(rec["config"]["out"]) / "best"
        summary = evaluate(f"ppo:{folder}", suite, executor="serial").summary
        scored.append((summary["insertion_error_km"]["median"], rec, folder, summary))
    median, chosen, folder, summary = min(scored, key=lambda s: s[0])
    reference = evaluate("mass-law", suite, executor="serial").summary
    metadata = json.loads((folder / "metadata.json").read_text(encoding="utf-8"))
    metadata["record"] = {
        "agent": chosen["config"]["agent"],
        "command": command,
        "scenario": scenario,
        "config": chosen["config"],
        "hyperparameters": chosen["hyperparameters"],
        "reward_revision": REWARD_REVISION,
        "seeds": [r["config"]["seed"] for r in records],
        "timesteps_per_seed": chosen["timesteps"],
        "selected_seed": chosen["config"]["seed"],
        "selected_checkpoint_timesteps": metadata["record"].get("timesteps"),
        "wall_s_selected_seed": chosen["wall_s"],
        "wall_s_all_seeds": sum(r["wall_s"] for r in records),
        "decisions_per_s": chosen["decisions_per_s"],
        "hardware_note": f"{os.cpu_count()} cores, one training process per seed, torch "
        f"{chosen.get('torch_threads', 1)} thread(s)",
        "selection": {
            "suite": suite.to_json(),
            "insertion_error_median_km": median,
            "insertion_error_p95_km": summary["insertion_error_km"]["p95"],
            "success_rate": summary["success_rate"],
            "mass_law_median_km": reference["insertion_error_km"]["median"],
            "per_seed_median_km": {str(r["config"]["seed"]): m for m, r, _, _ in scored},
        },
        "training_provenance": chosen.get("provenance"),
        "provenance": provenance(),
    }
    dest = Path(destination)
    write_bytes_atomic(dest / "policy.pt", (folder / "policy.pt").read_bytes())
    curves = {r["config"]["seed"]: r["curve"] for r in records}
    write_json_atomic(dest / "curves.json", {str(k): v for k, v in curves.items()})
    per_point = int(chosen["config"]["eval_episodes"])
    curve_suite = Suite(scenario, per_point, SELECTION_SEED)
    plot_training_curves(
        curves,
        dest / "training_curves.png",
        f"{chosen['config']['agent']} on {scenario}: {len(records)} seeds, "
        f"{per_point} selection episodes per point",
        reference_km=evaluate("mass-law", curve_suite, executor="serial").summary[
            "insertion_error_km"
        ]["median"],
    )
    write_json_atomic(dest / "metadata.json", metadata)
    return metadata
