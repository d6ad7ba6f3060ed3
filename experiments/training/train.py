"""Training PPO agents (``ascent train ppo``), readable top to bottom.

:func:`train` runs these steps in order, each a function of this module:

1. :func:`agent_settings`: the hyperparameters from ``agents/hyperparams/ppo.yml`` (RL Zoo
   format, ``yaml.safe_load``), optionally overridden per run (``TrainConfig.overrides``, e.g.
   by a sweep). The YAML's ``callback:`` entries are instantiated (:func:`build_callbacks`),
   and its ``env_wrapper:`` entry read (:func:`hold_schedule`), but only from this project's
   own classes: a hyperparameter file names no other code.
2. :func:`make_env`: the training env. The plain agent: the native vector env through
   :class:`~ascent_gym.agents.sb3_vec.AscentSB3VecEnv`, each row holding its decisions over
   5 s by the rule of :class:`~ascent_gym.agents.action_hold.HoldActionEnv` (``vec_env:
   native``, the default), or SB3's ``DummyVecEnv`` over ``HoldActionEnv`` (``vec_env:
   dummy`` in the YAML block or the run's overrides: the same transitions, several times
   slower); the residual agent (it acts only in the guidance's terminal window, so one SB3
   step is one decision that matters): the native vector env through
   :class:`~ascent_gym.agents.residual_vec.ResidualSB3VecEnv`, or ``DummyVecEnv`` over
   :class:`~ascent_gym.agents.residual.ResidualWindowEnv` (``vec_env: dummy``, fault
   randomisation, noise: the same transitions).
3. :func:`make_model`: ``VecNormalize`` (observations and returns) and stable-baselines3 PPO,
   seeded, or both loaded from the run's checkpoint; torch on one thread unless told otherwise
   (:mod:`ascent_gym.agents.threads`, ``--torch-threads``), so the same seed and
   hardware give the same training curve. With a ``behaviour_cloning:`` block (the plain
   agent), :func:`clone_expert` first fits the new actor to a guidance law by imitation
   (:mod:`ascent_gym.agents.behaviour_cloning`) and installs the fit's observation statistics
   in ``VecNormalize``; PPO then fine-tunes from those weights.
4. ``model.learn`` with :class:`EvaluationCallback`: every ``eval_every`` steps,
   :func:`evaluate_and_checkpoint`: evaluation through the evaluation protocol (insertion
   error, on a suite seeded apart from the leaderboard's), the best agent exported safely
   (``agents/ppo.py``), the curve written to ``curve.json``, and a checkpoint (SB3 model,
   ``VecNormalize`` statistics, curve and best-so-far) written so that an interrupted run
   resumes from it (``resume=True``). The run directory holds the resolved config, seed,
   package version and git commit (``run.json``).

Several seeds train in parallel with :func:`train_seeds`; :func:`ship` picks the best of them
on the selection suite and writes it as a shipped agent.

The 3-D agents (``ppo-3d``, ``ppo-residual-3d``: pitch and yaw on ``Ascent3DEnv-v0``, the
residual one over UPFG) go through the same steps; the evaluation protocol flies their
selection suites on the 3-D task (a 3-D preset's suite is a 3-D suite).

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
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecFrameStack, VecNormalize

import ascent_gym.agents
import ascent_gym.envs  # registers AscentEnv-v0 and Ascent3DEnv-v0
from ascent_gym.agents.action_hold import HoldActionEnv, HoldSchedule, YawAuthorityEnv
from ascent_gym.agents.behaviour_cloning import (
    CriticWarmup,
    actor_moved,
    cloning_options,
    warm_start,
)
from ascent_gym.agents.curriculum import JumpStartSchedule, jump_start_options, jump_start_wrapper
from ascent_gym.agents.fault_randomization import FaultMixEnv, fault_variants
from ascent_gym.agents.history import check_frames
from ascent_gym.agents.ppo import export_agent
from ascent_gym.agents.registry import PolicySpec
from ascent_gym.agents.residual import DEFAULT_WINDOW_S, ResidualWindowEnv
from ascent_gym.agents.residual_vec import SLOTS, ResidualSB3VecEnv, draws_only_at_starts
from ascent_gym.agents.sb3_vec import AscentSB3VecEnv
from ascent_gym.agents.threads import set_torch_threads
from ascent_gym.envs.task.codec import OBSERVATION_BOUND
from ascent_gym.envs.task.files import write_bytes_atomic, write_json_atomic
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, DEFAULT_SCENARIO_3D
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.results_files import provenance
from ascent_gym.experiments.evaluation.suite import Suite

HYPERPARAMS = Path(ascent_gym.agents.__file__).resolve().parent / "hyperparams" / "ppo.yml"
#: Evaluation suite seed for checkpoint selection, apart from the leaderboard's seed 0.
SELECTION_SEED = 1_000_003
CALLBACK_MODULE = "ascent_gym.agents.callbacks"
AGENT_KEYS = {
    "ppo": "AscentEnv-v0",
    "ppo-residual": "ascent-gym-residual",
    "ppo-3d": "Ascent3DEnv-v0",
    "ppo-residual-3d": "ascent-gym-residual-3d",
    "ppo-residual-actuator": "ascent-gym-residual-actuator",
}
#: The env each agent trains on.
ENV_IDS = {
    "ppo": "AscentEnv-v0",
    "ppo-residual": "AscentEnv-v0",
    "ppo-3d": "Ascent3DEnv-v0",
    "ppo-residual-3d": "Ascent3DEnv-v0",
    "ppo-residual-actuator": "AscentEnv-v0",
}
#: Each agent's default scenario (``ascent train`` without ``--scenario``).
DEFAULT_SCENARIOS = {
    "ppo": DEFAULT_SCENARIO,
    "ppo-residual": DEFAULT_SCENARIO,
    "ppo-3d": DEFAULT_SCENARIO_3D,
    "ppo-residual-3d": DEFAULT_SCENARIO_3D,
    "ppo-residual-actuator": "falcon9-leo200-actuator",
}
#: The policy a shipped agent's selection is set beside (its metadata's reference median).
REFERENCE_POLICIES = {"AscentEnv-v0": "mass-law", "Ascent3DEnv-v0": "upfg"}
#: Agents set beside another policy than their env's (a residual over UPFG: UPFG).
AGENT_REFERENCE_POLICIES = {"ppo-residual-actuator": "upfg"}
CHECKPOINT = "checkpoint"
HOLD_WRAPPER = "ascent_gym.agents.action_hold.HoldActionEnv"
#: The plain agent's training batch: the native vector env with the hold, or DummyVecEnv.
VEC_ENVS = ("native", "dummy")
#: VecNormalize's observation clip (when observations are normalised).
CLIP_OBS = 10.0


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


@dataclass(frozen=True)
class AgentSettings:
    """The hyperparameter block split into what shapes the env and the agent, and PPO's own.

    ``hold`` is the plain agent's decision schedule (:class:`HoldActionEnv` keyword
    arguments; None: one decision per env step, on the native vector env);
    ``residual_scale``, ``window_s`` and ``residual_base`` (the guidance corrected; None: the
    mass-law) are the residual agent's; ``yaw_authority_rad`` is the yaw a 3-D plain agent's
    full output commands (None: the env's yaw limit); ``vec_env`` is the agent's
    training batch (one of :data:`VEC_ENVS`); ``ppo`` holds the arguments left for SB3's
    ``PPO``.
    """

    n_envs: int
    normalize: bool
    residual_scale: float | None
    window_s: float | None
    hold: dict[str, float] | None
    callbacks: Any
    ppo: dict[str, Any]
    residual_base: str | None = None
    yaw_authority_rad: float | None = None
    vec_env: str = "native"
    #: Training-only domain randomisation: one fault-model field and its values, one drawn per
    #: episode (:mod:`ascent_gym.agents.fault_randomization`); None: the scenario as it is.
    fault_randomization: dict[str, list[float]] | None = None
    jump_start: dict[str, Any] | None = None  # the plain agent's curriculum (agents.curriculum)
    #: The plain agent's warm start by imitation (agents.behaviour_cloning); None: PPO alone.
    behaviour_cloning: dict[str, Any] | None = None
    #: Decision observations the network reads (agents/history.py); 1: the observation alone.
    observation_history: int = 1

    @property
    def decision_interval_s(self) -> float | None:
        """The plain agent's coarse decision interval, if it holds its actions."""
        return None if self.hold is None else self.hold["decision_interval_s"]

    @property
    def fine_decisions(self) -> dict[str, float] | None:
        """The finer schedule near the end (``fine_interval_s``, ``fine_time_to_go_s``), if any."""
        fine = {k: v for k, v in (self.hold or {}).items() if k != "decision_interval_s"}
        return fine or None


def agent_settings(config: TrainConfig) -> AgentSettings:
    """The run's :class:`AgentSettings`, from its hyperparameters and ``config.n_envs``.

    Raises
    ------
    ValueError
        For a decision hold asked of the residual agent, or a bad ``env_wrapper`` entry.
    """
    hp = hyperparameters(config.agent, config.overrides)
    n_envs = config.n_envs or int(hp["n_envs"])
    for key in ("n_envs", "n_timesteps"):
        hp.pop(key, None)
    residual = hp.pop("residual_scale", None)
    normalize = bool(hp.pop("normalize", True))
    callbacks = hp.pop("callback", None)
    window = hp.pop("residual_window_s", None)
    base = hp.pop("residual_base", None)
    hold = hold_schedule(hp.pop("env_wrapper", None))
    yaw = hp.pop("yaw_authority_rad", None)
    vec_env = hp.pop("vec_env", "native")
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env {vec_env!r}: expected one of {VEC_ENVS}")
    randomization = hp.pop("fault_randomization", None)
    jump = jump_start_options(hp.pop("jump_start", None))
    frames = check_frames(hp.pop("observation_history", 1), f"{config.agent} hyperparameters")
    if jump is not None and hold is None:
        raise ValueError("jump_start is for the plain agent with a decision hold")
    cloning = cloning_options(hp.pop("behaviour_cloning", None))
    if cloning is not None and (
        hold is None or jump is not None or ENV_IDS[config.agent] != "AscentEnv-v0"
    ):
        raise ValueError("behaviour_cloning is for the plain planar agent, without jump_start")
    if cloning is not None and frames > 1:
        raise ValueError("behaviour_cloning fits single observations: not with observation_history")
    if cloning is not None and not normalize:
        raise ValueError("behaviour_cloning fits normalised observations: it needs normalize: true")
    if hold is not None and residual is not None:
        raise ValueError("decision_interval_s is for the plain agent, not the residual one")
    if yaw is not None and (hold is None or ENV_IDS[config.agent] != "Ascent3DEnv-v0"):
        raise ValueError("yaw_authority_rad is for the plain 3-D agent with a decision hold")
    if residual is not None and window is None:
        window = DEFAULT_WINDOW_S
    return AgentSettings(
        n_envs,
        normalize,
        residual,
        window,
        hold,
        callbacks,
        hp,
        base,
        None if yaw is None else float(yaw),
        vec_env,
        randomization,
        jump,
        cloning,
        frames,
    )


def _single_env(config: TrainConfig, settings: AgentSettings) -> gym.Env:
    if settings.fault_randomization is None:
        env = gym.make(ENV_IDS[config.agent], scenario=config.scenario)
    else:
        variants = fault_variants(config.scenario, settings.fault_randomization)
        env = FaultMixEnv([gym.make(ENV_IDS[config.agent], scenario=v) for v in variants])
    if settings.residual_scale is not None:
        assert settings.window_s is not None
        return ResidualWindowEnv(
            env, settings.residual_scale, settings.window_s, settings.residual_base or "mass-law"
        )
    assert settings.hold is not None
    if settings.yaw_authority_rad is not None:
        env = YawAuthorityEnv(env, settings.yaw_authority_rad)
    if settings.jump_start is not None:
        env = jump_start_wrapper(env, settings.jump_start, settings.hold["decision_interval_s"])
    return HoldActionEnv(env, **settings.hold)


def make_env(config: TrainConfig, seed: int, settings: AgentSettings | None = None) -> VecEnv:
    """The SB3 training env of ``config``, seeded with ``seed`` (not yet normalised).

    The plain agent: the native vector env through
    :class:`~ascent_gym.agents.sb3_vec.AscentSB3VecEnv` with its decision hold (one SB3 step
    per decision of every row); with ``vec_env: dummy``, SB3's ``DummyVecEnv`` over
    :class:`~ascent_gym.agents.action_hold.HoldActionEnv`, which flies the same transitions.
    A 3-D plain agent's ``yaw_authority_rad`` maps its yaw output on either path (as
    :class:`~ascent_gym.agents.action_hold.YawAuthorityEnv`). A ``jump_start:`` block puts
    :class:`~ascent_gym.agents.curriculum.JumpStartEnv` under ``HoldActionEnv`` on the
    ``DummyVecEnv`` path (the mass-law flies a drawn first part of each episode; :func:`train`
    anneals it away). The residual agent acts only in the guidance's terminal window, so one
    SB3 step is one decision that matters: on the native vector env (a few rows per env) through
    :class:`~ascent_gym.agents.residual_vec.ResidualSB3VecEnv`; with ``vec_env: dummy``, a
    ``fault_randomization:`` block or a scenario whose steps draw from the generator (noise,
    navigation errors), ``DummyVecEnv`` over
    :class:`~ascent_gym.agents.residual.ResidualWindowEnv`, which flies the same transitions. An
    ``observation_history:`` of more than one stacks that many decision observations with
    SB3's ``VecFrameStack`` (the rule :class:`~ascent_gym.agents.history.ObservationHistory`
    repeats at evaluation).
    """
    settings = settings or agent_settings(config)
    env: VecEnv | None = None
    if settings.residual_scale is not None:
        if settings.vec_env == "native" and settings.fault_randomization is None:
            venv = gym.make_vec(
                ENV_IDS[config.agent],
                num_envs=SLOTS * settings.n_envs,
                vectorization_mode="vector_entry_point",
                scenario=config.scenario,
            )
            if draws_only_at_starts(venv.task):
                assert settings.window_s is not None
                env = ResidualSB3VecEnv(
                    venv,
                    settings.residual_scale,
                    settings.window_s,
                    settings.residual_base or "mass-law",
                )
    # the jump start flies one env's episode with the guide: DummyVecEnv over HoldActionEnv
    elif (settings.hold is None or settings.vec_env == "native") and not settings.jump_start:
        venv = gym.make_vec(
            ENV_IDS[config.agent],
            num_envs=settings.n_envs,
            vectorization_mode="vector_entry_point",
            scenario=config.scenario,
        )
        hold = None if settings.hold is None else HoldSchedule(**settings.hold)
        env = AscentSB3VecEnv(venv, hold, settings.yaw_authority_rad)
    if env is None:
        env = DummyVecEnv([partial(_single_env, config, settings)] * settings.n_envs)
    env.seed(seed)
    if settings.observation_history > 1:
        env = VecFrameStack(env, settings.observation_history)
    return env


def make_model(
    config: TrainConfig,
    env: VecEnv,
    settings: AgentSettings,
    saved: Mapping[str, Any] | None = None,
) -> tuple[PPO, VecNormalize]:
    """PPO and its ``VecNormalize`` over ``env``: new, or loaded from the checkpoint ``saved``.

    Without observation normalisation the statistics are still kept (and exported as identity
    statistics): one code path for both.
    """
    ppo = dict(settings.ppo)
    if saved is not None:
        folder = Path(config.out) / CHECKPOINT
        norm = VecNormalize.load(str(folder / saved["vecnormalize"]), env)
        model = PPO.load(
            folder / saved["model"],
            env=norm,
            tensorboard_log=config.tensorboard,
            custom_objects={
                "learning_rate": _schedule(ppo["learning_rate"]),
                "lr_schedule": _schedule(ppo["learning_rate"]),
                "clip_range": _schedule(ppo["clip_range"]),
            },
        )
        return model, norm
    norm = VecNormalize(
        env,
        norm_obs=settings.normalize,
        norm_reward=settings.normalize,
        clip_obs=CLIP_OBS,
        gamma=float(ppo["gamma"]),
    )
    model = PPO(
        ppo.pop("policy"),
        norm,
        seed=config.seed,
        verbose=0,
        learning_rate=_schedule(ppo.pop("learning_rate")),
        clip_range=_schedule(ppo.pop("clip_range")),
        tensorboard_log=config.tensorboard,
        **ppo,
    )
    return model, norm


@dataclass
class RunState:
    """A run so far: its curve, best selection median, clock origin, training episodes' errors.

    ``rollout_errors`` holds the insertion errors of the exploring policy's episodes since the
    previous evaluation.
    """

    curve: list[dict[str, Any]]
    best_median_km: float
    started: float
    rollout_errors: list[float] = field(default_factory=list)
    #: The behaviour-cloning warm start's record, if the run had one.
    cloning: dict[str, Any] | None = None

    @classmethod
    def begin(cls, saved: Mapping[str, Any] | None) -> RunState:
        """A new run's state, or the one a checkpoint ``saved`` goes on from."""
        if saved is None:
            return cls([], math.inf, time.perf_counter())
        elapsed = float(saved["wall_s"])
        return cls(
            list(saved["curve"]),
            float(saved["best_median_km"]),
            time.perf_counter() - elapsed,
            cloning=saved.get("behaviour_cloning"),
        )

    @property
    def wall_s(self) -> float:
        """Seconds of training so far (resumed runs included)."""
        return time.perf_counter() - self.started


def export(
    model: PPO,
    norm: VecNormalize,
    settings: AgentSettings,
    folder: Path,
    record: dict[str, Any] | None = None,
) -> None:
    """Write the model as a safe agent folder (:func:`~ascent_gym.agents.ppo.export_agent`)."""
    # Without observation normalisation the agent saw raw observations: identity stats.
    mean = norm.obs_rms.mean if settings.normalize else np.zeros_like(norm.obs_rms.mean)
    var = norm.obs_rms.var if settings.normalize else np.ones_like(norm.obs_rms.var) - 1e-8
    export_agent(
        model,
        folder,
        obs_mean=mean,
        obs_var=var,
        clip_obs=CLIP_OBS
        if settings.normalize
        else OBSERVATION_BOUND,  # VecNormalize clips only then
        residual_scale=settings.residual_scale,
        residual_window_s=settings.window_s,
        decision_interval_s=settings.decision_interval_s,
        fine_decisions=settings.fine_decisions,
        record=record,
        residual_base=settings.residual_base,
        yaw_authority_rad=settings.yaw_authority_rad,
        observation_history=settings.observation_history,
    )


def save_checkpoint(
    config: TrainConfig, run: RunState, model: PPO, norm: VecNormalize, step: int
) -> None:
    """Write the checkpoint a resumed run starts from; the previous one stays whole until then.

    Files are named by step, then ``state.json`` (the commit point) names them, so an
    interruption anywhere leaves the previous checkpoint usable.
    """
    folder = Path(config.out) / CHECKPOINT
    model_name, norm_name = f"model-{step}.zip", f"vecnormalize-{step}.pkl"
    buffer = io.BytesIO()
    model.save(buffer)
    write_bytes_atomic(folder / model_name, buffer.getvalue())
    # VecNormalize.save is pickle.dump(self) (its __getstate__ drops the wrapped env).
    write_bytes_atomic(folder / norm_name, pickle.dumps(norm))
    write_json_atomic(
        folder / "state.json",
        {
            "config": asdict(config),
            "timesteps": step,
            "model": model_name,
            "vecnormalize": norm_name,
            "curve": run.curve,
            "best_median_km": run.best_median_km if math.isfinite(run.best_median_km) else 1e300,
            "wall_s": run.wall_s,
            "behaviour_cloning": run.cloning,
        },
    )
    for old in folder.glob("*-*.*"):
        if old.name not in (model_name, norm_name):
            old.unlink()


def evaluate_and_checkpoint(
    config: TrainConfig,
    settings: AgentSettings,
    run: RunState,
    model: PPO,
    norm: VecNormalize,
    step: int,
    report: Callable[[dict[str, Any], Path], None] | None = None,
) -> dict[str, Any]:
    """Evaluate the current agent on the selection suite; keep the best; checkpoint the run.

    The agent is exported to ``out/last`` and flown through the evaluation protocol on
    ``config.eval_episodes`` episodes of the selection suite (seed :data:`SELECTION_SEED`);
    a lower median insertion error than any before exports it to ``out/best`` too (after a
    behaviour-cloning warm start, only once PPO has changed the actor: ``actor_trained`` in
    the point). The curve point is appended and written to ``curve.json``; returns it.
    """
    out = Path(config.out)
    export(model, norm, settings, out / "last")
    summary = selection_summary(
        f"ppo:{out / 'last'}", config.agent, config.scenario, config.eval_episodes
    )
    median = summary["insertion_error_km"]["median"]
    errors = run.rollout_errors
    point = {
        "timesteps": step,
        "training_insertion_error_median_km": float(np.median(errors)) if errors else None,
        "insertion_error_median_km": median,
        "insertion_error_p95_km": summary["insertion_error_km"]["p95"],
        "success_rate": summary["success_rate"],
        "wall_s": run.wall_s,
    }
    run.curve.append(point)
    errors.clear()
    model.logger.record("eval/insertion_error_median_km", median)
    model.logger.record("eval/success_rate", summary["success_rate"])
    # a warm-started run ships an actor PPO has trained, never the clone it started from
    trained = run.cloning is None or actor_moved(model.policy, Path(config.out) / "cloned")
    if run.cloning is not None:
        point["actor_trained"] = trained
    if median < run.best_median_km and trained:
        run.best_median_km = median
        export(model, norm, settings, out / "best", {"timesteps": step, "config": asdict(config)})
    write_json_atomic(out / "curve.json", run.curve)
    save_checkpoint(config, run, model, norm, step)
    if report is not None:
        report(point, out / "last")
    return point


class EvaluationCallback(BaseCallback):
    """Every ``config.eval_every`` steps, :func:`evaluate_and_checkpoint`; progress per rollout.

    It also collects the insertion errors of the training episodes that end (the curve's
    ``training_insertion_error_median_km``).
    """

    def __init__(
        self,
        config: TrainConfig,
        settings: AgentSettings,
        run: RunState,
        norm: VecNormalize,
        report: Callable[[dict[str, Any], Path], None] | None,
        progress: Callable[[int, int], None] | None,
    ) -> None:
        super().__init__()
        self.config, self.settings, self.run, self.norm = config, settings, run, norm
        self.report, self.progress = report, progress

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done and "insertion_error_km" in info:
                self.run.rollout_errors.append(float(info["insertion_error_km"]))
        every, step = self.config.eval_every, self.num_timesteps
        if step // every > (step - self.settings.n_envs) // every:
            evaluate_and_checkpoint(
                self.config, self.settings, self.run, self.model, self.norm, step, self.report
            )
        return True

    def _on_rollout_end(self) -> None:
        if self.progress is not None:
            total = self.config.timesteps
            self.progress(min(self.num_timesteps, total), total)


def clone_expert(
    config: TrainConfig, settings: AgentSettings, model: PPO, norm: VecNormalize
) -> dict[str, Any]:
    """Warm-start the actor by imitating an expert (:mod:`ascent_gym.agents.behaviour_cloning`).

    The fit's observation statistics become ``VecNormalize``'s, frozen for the whole run (so
    is the return scale, left at 1: the rewards are O(1)): with running statistics the cloned
    actor's inputs drift under it, which measured took it from 0.14 km to 1.5 km median within
    10 k decisions at a learning rate of zero. The cloned
    actor, before any PPO update, is exported to ``out/cloned`` and flown on the selection
    suite; its median is in the returned record (it is not a candidate for ``out/best``: the
    shipped agent is one PPO has trained).
    """
    assert settings.behaviour_cloning is not None and settings.hold is not None
    started = time.perf_counter()
    mean, var, record = warm_start(
        model.policy,
        ENV_IDS[config.agent],
        config.scenario,
        HoldSchedule(**settings.hold),
        settings.behaviour_cloning,
        config.seed,
    )
    norm.obs_rms.mean = mean.astype(np.float64)
    norm.obs_rms.var = var.astype(np.float64)
    norm.obs_rms.count = float(record["rounds"][-1]["samples"])
    norm.training = False  # frozen: a fit this precise is moved by drifting input statistics
    record["wall_s"] = time.perf_counter() - started
    folder = Path(config.out) / "cloned"
    export(model, norm, settings, folder, {"timesteps": 0, "behaviour_cloning": record})
    summary = selection_summary(
        f"ppo:{folder}", config.agent, config.scenario, config.eval_episodes
    )
    record["selection_median_km"] = summary["insertion_error_km"]["median"]
    record["selection_p95_km"] = summary["insertion_error_km"]["p95"]
    return record


def selection_summary(spec: PolicySpec, agent: str, scenario: str, episodes: int) -> dict[str, Any]:
    """``spec`` on ``episodes`` selection episodes (seed :data:`SELECTION_SEED`) of its task.

    Through the evaluation protocol, which flies either task (the suite resolves the scenario's
    task: a 3-D preset flies the 3-D one).
    """
    suite = Suite(scenario, episodes, SELECTION_SEED)
    return evaluate(spec, suite, executor="serial").summary


def _require_tensorboard(config: TrainConfig) -> None:
    if config.tensorboard is None:
        return
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        raise ValueError(
            "--tensorboard needs the tensorboard package (pip install tensorboard)"
        ) from None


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
    _require_tensorboard(config)
    out = Path(config.out)
    saved = _check_resumable(out, config) if resume else None
    started_provenance = provenance()  # the code this run starts with (HEAD may move later)
    threads = set_torch_threads()  # one unless told otherwise (agents.threads)
    settings = agent_settings(config)
    callbacks = build_callbacks(settings.callbacks)
    if settings.jump_start is not None:
        callbacks.append(JumpStartSchedule(settings.jump_start["end_fraction"]))
    if settings.behaviour_cloning is not None and settings.behaviour_cloning["critic_warmup"]:
        callbacks.append(CriticWarmup(settings.behaviour_cloning["critic_warmup"]))
    env = make_env(config, config.seed, settings)
    model, norm = make_model(config, env, settings, saved)
    hp = hyperparameters(config.agent, config.overrides)
    write_json_atomic(out / "config.json", {"config": asdict(config), "hyperparameters": hp})

    run = RunState.begin(saved)
    if settings.behaviour_cloning is not None and saved is None:
        run.cloning = clone_expert(config, settings, model, norm)
    model.learn(
        config.timesteps - (saved["timesteps"] if saved else 0),
        callback=[*callbacks, EvaluationCallback(config, settings, run, norm, report, progress)],
        reset_num_timesteps=saved is None,
        tb_log_name=config.agent,
    )
    if not run.curve or run.curve[-1]["timesteps"] != model.num_timesteps:
        evaluate_and_checkpoint(config, settings, run, model, norm, model.num_timesteps, report)

    record = {
        "config": asdict(config),
        "hyperparameters": hp,
        "timesteps": model.num_timesteps,
        "wall_s": run.wall_s,
        "decisions_per_s": model.num_timesteps / run.wall_s,
        "best_insertion_error_median_km": run.best_median_km
        if math.isfinite(run.best_median_km)
        else None,  # no candidate yet: a warm start still in its critic warm-up
        "behaviour_cloning": run.cloning,
        "torch_threads": threads,
        "curve": run.curve,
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
    from ascent_gym.envs.task.reward import REWARD_REVISION
    from ascent_gym.experiments.reports.plots import plot_training_curves

    if not records:
        raise ValueError("ship needs at least one trained run")
    scenario = records[0]["config"]["scenario"]
    agent = records[0]["config"]["agent"]
    reference_policy = AGENT_REFERENCE_POLICIES.get(agent, REFERENCE_POLICIES[ENV_IDS[agent]])
    suite = Suite(scenario, selection_episodes, SELECTION_SEED)
    scored = []
    for rec in records:
        folder = Path(rec["config"]["out"]) / "best"
        summary = selection_summary(f"ppo:{folder}", agent, scenario, selection_episodes)
        scored.append((summary["insertion_error_km"]["median"], rec, folder, summary))
    median, chosen, folder, summary = min(scored, key=lambda s: s[0])
    cloning = chosen.get("behaviour_cloning")
    if cloning is not None:  # the clone PPO started from, on the same episodes
        clone = Path(chosen["config"]["out"]) / "cloned"
        cloned = selection_summary(f"ppo:{clone}", agent, scenario, selection_episodes)
        cloning = {
            **cloning,
            "before_ppo_selection_median_km": cloned["insertion_error_km"]["median"],
            "before_ppo_selection_p95_km": cloned["insertion_error_km"]["p95"],
        }
    reference = selection_summary(reference_policy, agent, scenario, selection_episodes)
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
        "behaviour_cloning": cloning,
        "hardware_note": f"{os.cpu_count()} cores, one training process per seed, torch "
        f"{chosen.get('torch_threads', 1)} thread(s)",
        "selection": {
            "suite": suite.to_json(),
            "insertion_error_median_km": median,
            "insertion_error_p95_km": summary["insertion_error_km"]["p95"],
            "success_rate": summary["success_rate"],
            f"{reference_policy.replace('-', '_')}_median_km": reference["insertion_error_km"][
                "median"
            ],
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
    plot_training_curves(
        curves,
        dest / "training_curves.png",
        f"{chosen['config']['agent']} on {scenario}\n{len(records)} seeds, "
        f"{per_point} selection episodes per point",
        reference_km=selection_summary(reference_policy, agent, scenario, per_point)[
            "insertion_error_km"
        ]["median"],
        reference_label=reference_policy,
    )
    write_json_atomic(dest / "metadata.json", metadata)
    return metadata
