"""Behaviour-cloning warm start for the plain agent: imitate a guidance law, then PPO.

Plain PPO plateaued at 1.7 km on the planar task: its gradient, estimated from a reward paid
once at cutoff, is too noisy to set a pitch program as precisely as a guidance law does.
Supervised regression onto an expert's actions has no credit to assign and gets much closer.
The expert (a registered guidance law, :data:`EXPERTS`; UPFG by default) is a training-time
teacher only: the agent it starts flies alone at evaluation.

The data are gathered on the agent's own decision schedule
(:class:`~ascent_gym.agents.action_hold.HoldSchedule`: the instants where it decides at
evaluation), from dispersed training episodes of the native vector env:

* round 0 (DART): the expert flies ``episodes`` episodes with Gaussian noise of standard
  deviation ``noise`` (action units) added to each held decision; the label is the expert's
  clean action, so the data cover the states just off the expert's path;
* rounds 1 to ``dagger_rounds`` (DAgger): the learner flies, and the expert, called on every
  env step of the flown trajectory so its memory follows it (as
  :mod:`ascent_gym.agents.residual` runs its base), labels the learner's states; the rounds'
  data are pooled.

After each round the actor's mean (the SB3 policy's ``mlp_extractor.policy_net`` and
``action_net``) is fitted to the pooled data by a Huber loss (``huber_delta``: the cutoff's
last labels swing by tens of degrees and would otherwise set the fit), and the learner flies
the next round's episodes; their median insertion error scores the fit, and the best-scoring
round's weights are kept. Observations are normalised by round 0's mean and variance, which the
caller installs as ``VecNormalize``'s statistics, so PPO fine-tunes the network on the inputs it
was fitted on. Each round flies its own episodes, seeded by :func:`round_seed` from the run
seed on a stream apart from the evaluation suites'. The block's ``critic_warmup`` is for the
PPO that follows (:class:`CriticWarmup`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from ascent_gym.agents.action_hold import DecisionClock, HoldSchedule
from ascent_gym.agents.registry import build_policy
from ascent_gym.baselines.policy import check_mask, task_of
from ascent_gym.envs.targeting.dispersions import episode_seed

#: The guidance laws the agent may imitate.
EXPERTS = ("upfg", "mass-law")
#: A ``behaviour_cloning:`` block's keys and their defaults.
DEFAULTS: dict[str, Any] = {
    "expert": "upfg",
    "episodes": 100,
    "dagger_rounds": 5,
    "noise": 0.01,
    "epochs": 60,
    "learning_rate": 1e-3,
    "batch_size": 256,
    "huber_delta": 0.01,
    "critic_warmup": 0.0,
}
#: Base of the cloning episodes' seed stream (apart from the suites' 0 and 1000003).
SEED_STREAM = 2_000_003
#: VecNormalize's observation clip, which the fitted network sees as well.
CLIP_OBS = 10.0


def cloning_options(entry: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """A ``behaviour_cloning:`` hyperparameter block, checked, with :data:`DEFAULTS` filled in.

    Raises
    ------
    ValueError
        One line naming the key: an unknown key, an expert not in :data:`EXPERTS`, a count
        that is not a positive integer (``dagger_rounds``: not negative), a rate, noise or
        delta that is not a finite number (positive; ``noise``: not negative).
    """
    if entry is None:
        return None
    if not isinstance(entry, Mapping):
        raise ValueError(f"behaviour_cloning {entry!r}: expected a mapping of {sorted(DEFAULTS)}")
    unknown = sorted(set(entry) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"behaviour_cloning: unknown key(s) {unknown}; keys: {sorted(DEFAULTS)}")
    options = {**DEFAULTS, **entry}
    if options["expert"] not in EXPERTS:
        raise ValueError(f"behaviour_cloning.expert {options['expert']!r}: one of {EXPERTS}")
    for key, least in (("episodes", 1), ("dagger_rounds", 0), ("epochs", 1), ("batch_size", 1)):
        value = options[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"behaviour_cloning.{key} = {value!r}: an integer >= {least}")
    for key, positive in (("noise", False), ("learning_rate", True), ("huber_delta", True)):
        value = options[key]
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
            or (positive and value == 0)
        ):
            kind = "a positive number" if positive else "a number >= 0"
            raise ValueError(f"behaviour_cloning.{key} = {value!r}: {kind}")
        options[key] = float(value)
    warmup = options["critic_warmup"]
    if isinstance(warmup, bool) or not isinstance(warmup, int | float) or not 0 <= warmup < 1:
        raise ValueError(f"behaviour_cloning.critic_warmup = {warmup!r}: a fraction in [0, 1)")
    options["critic_warmup"] = float(warmup)
    return options


def round_seed(seed: int, round_index: int) -> int:
    """The reset seed of round ``round_index``'s episodes in a run seeded ``seed``."""
    return episode_seed(SEED_STREAM + seed, round_index)


@dataclass(frozen=True)
class LabelledFlights:
    """One round's data: observations at the decision instants, the expert's actions there.

    ``insertion_error_km`` has one entry per episode (``inf`` for an episode that failed).
    """

    observations: np.ndarray
    labels: np.ndarray
    insertion_error_km: np.ndarray

    @property
    def median_km(self) -> float:
        """Median insertion error of the flown episodes (failures count as infinite)."""
        return float(np.median(self.insertion_error_km))


def fly_labelled(
    env: Any,
    expert: Any,
    schedule: HoldSchedule,
    seed: int,
    *,
    learner: Any = None,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> LabelledFlights:
    """Fly every row of the vector ``env`` once (seeded ``seed``), labelled by ``expert``.

    Without ``learner`` the expert flies, its decision held per ``schedule`` with ``noise``
    (from ``rng``) added; with one, the learner (a batched policy) flies. Either way the expert
    is called on every env step, and its clean action at each decision instant of ``schedule``
    is the label of that step's observation.
    """
    if learner is None and noise > 0 and rng is None:
        raise ValueError("fly_labelled: noise on the expert's actions needs an rng")
    n = env.num_envs
    clock = DecisionClock(schedule, task_of(env).codec)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    if learner is not None:
        learner.reset()
    active = np.ones(n, dtype=bool)
    held: np.ndarray | None = None
    observations, labels = [], []
    errors = np.full(n, math.inf)
    while active.any():
        clean = np.asarray(expert(obs), dtype=np.float32).reshape(n, -1)
        due = clock.due(obs)
        observations.append(obs[due & active])
        labels.append(clean[due & active])
        if learner is None:
            noisy = clean + noise * rng.standard_normal(clean.shape) if noise > 0 else clean
            held = noisy if held is None else np.where(due[:, None], noisy, held)
            action = np.clip(held, -1.0, 1.0).astype(np.float32)
        else:
            action = np.asarray(learner(obs), dtype=np.float32).reshape(n, -1)
        obs, _, terminated, truncated, info = env.step(action, rows=active)
        ended = active & (terminated | truncated)
        if "insertion_error_km" in info:
            known = ended & info["_insertion_error_km"]
            errors[known] = info["insertion_error_km"][known]
        active &= ~ended
    return LabelledFlights(np.concatenate(observations), np.concatenate(labels), errors)


def actor_mean(policy: Any, normalized: torch.Tensor) -> torch.Tensor:
    """The SB3 actor-critic ``policy``'s mean action for normalised observations."""
    features = policy.extract_features(normalized, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def actor_parameters(policy: Any) -> list[torch.nn.Parameter]:
    """The parameters the mean action depends on (the actor's MLP and its action head)."""
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]


def imitation_loss(
    policy: Any, normalized: np.ndarray, labels: np.ndarray, huber_delta: float
) -> float:
    """The Huber loss of ``policy``'s mean action against ``labels`` (clipped to [-1, 1])."""
    with torch.no_grad():
        x = torch.as_tensor(normalized, dtype=torch.float32)
        target = torch.as_tensor(np.clip(labels, -1.0, 1.0), dtype=torch.float32)
        return float(
            torch.nn.functional.huber_loss(actor_mean(policy, x), target, delta=huber_delta)
        )


def fit_actor(
    policy: Any,
    normalized: np.ndarray,
    labels: np.ndarray,
    *,
    epochs: int,
    learning_rate: float,
    batch_size: int,
    huber_delta: float,
    seed: int,
) -> float:
    """Fit the actor's mean to ``labels`` (Adam, cosine-annealed rate); the final loss.

    Shuffled by a torch generator seeded ``seed``, so a fit on one thread repeats exactly.
    """
    x = torch.as_tensor(normalized, dtype=torch.float32)
    target = torch.as_tensor(np.clip(labels, -1.0, 1.0), dtype=torch.float32)
    optimizer = torch.optim.Adam(actor_parameters(policy), lr=learning_rate)
    annealing = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, epochs)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=generator)
        for start in range(0, len(x), batch_size):
            rows = order[start : start + batch_size]
            loss = torch.nn.functional.huber_loss(
                actor_mean(policy, x[rows]), target[rows], delta=huber_delta
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        annealing.step()
    return imitation_loss(policy, normalized, labels, huber_delta)


class ClonedActor:
    """The network's deterministic action on the agent's schedule, as ``PPOAgent`` flies it.

    Batched; observations normalised by fixed statistics and clipped to :data:`CLIP_OBS`, the
    mean action clipped to [-1, 1] and held between decision instants.
    """

    batched = True

    def __init__(
        self, policy: Any, mean: np.ndarray, var: np.ndarray, schedule: HoldSchedule, codec: Any
    ) -> None:
        self.policy = policy
        self.mean = mean.astype(np.float32)
        self.std = np.sqrt(var.astype(np.float32) + 1e-8)
        self.clock = DecisionClock(schedule, codec)
        self._held: np.ndarray | None = None

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Rows in ``mask`` decide at their next call."""
        check_mask(mask)
        self.clock.reset(mask)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The held action of each row."""
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        normed = np.clip((obs - self.mean) / self.std, -CLIP_OBS, CLIP_OBS)
        with torch.no_grad():
            action = actor_mean(self.policy, torch.as_tensor(normed)).numpy()
        action = np.clip(action, -1.0, 1.0)
        due = self.clock.due(obs)
        if self._held is None or self._held.shape != action.shape:
            self._held = action
        self._held = np.where(due[:, None], action, self._held)
        return self._held


def warm_start(
    policy: Any,
    env_id: str,
    scenario: str,
    schedule: HoldSchedule,
    options: Mapping[str, Any],
    seed: int,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Fit ``policy``'s actor to the expert by DART and DAgger (module docstring), in place.

    Returns
    -------
    mean, var : numpy.ndarray
        The observation statistics the network was fitted with (round 0's data).
    record : dict
        Per round: samples pooled, final loss, the learner's median insertion error on the
        next round's episodes (km); and the round whose weights were kept.
    """
    env = gym.make_vec(
        env_id,
        num_envs=int(options["episodes"]),
        vectorization_mode="vector_entry_point",
        scenario=scenario,
    )
    task = task_of(env)
    expert = build_policy(options["expert"], task, batched=True)
    rng = np.random.default_rng(np.random.SeedSequence([SEED_STREAM, seed]))
    data = fly_labelled(env, expert, schedule, round_seed(seed, 0), noise=options["noise"], rng=rng)
    mean = data.observations.mean(axis=0)
    var = data.observations.var(axis=0)
    observations, labels = [data.observations], [data.labels]
    rounds: list[dict[str, Any]] = []
    best: tuple[float, int, dict[str, Any]] | None = None
    for k in range(int(options["dagger_rounds"]) + 1):
        x = np.concatenate(observations)
        normed = np.clip((x - mean) / np.sqrt(var + 1e-8), -CLIP_OBS, CLIP_OBS)
        loss = fit_actor(
            policy,
            normed,
            np.concatenate(labels),
            epochs=int(options["epochs"]),
            learning_rate=float(options["learning_rate"]),
            batch_size=int(options["batch_size"]),
            huber_delta=float(options["huber_delta"]),
            seed=seed * 1000 + k,
        )
        learner = ClonedActor(policy, mean, var, schedule, task.codec)
        flown = fly_labelled(env, expert, schedule, round_seed(seed, k + 1), learner=learner)
        rounds.append({"samples": len(x), "loss": loss, "learner_median_km": flown.median_km})
        if best is None or flown.median_km < best[0]:
            best = (flown.median_km, k, copy.deepcopy(policy.state_dict()))
        observations.append(flown.observations)
        labels.append(flown.labels)
    assert best is not None
    policy.load_state_dict(best[2])
    record = {"options": dict(options), "rounds": rounds, "kept_round": best[1]}
    return mean, var, record


def actor_moved(policy: Any, cloned_folder: Path) -> bool:
    """Whether ``policy``'s actor differs from the exported clone's in ``cloned_folder``.

    Read from its ``policy.pt`` (tensors only), so a resumed run answers as the first did.
    """
    state = torch.load(cloned_folder / "policy.pt", weights_only=True, map_location="cpu")
    own = policy.state_dict()
    keys = [k for k in own if k.startswith(("mlp_extractor.policy_net.", "action_net."))]
    return any(not torch.equal(own[k].cpu(), state[k]) for k in keys)


class CriticWarmup(BaseCallback):
    """Hold the cloned actor fixed while PPO's value function learns, for ``fraction`` of training.

    The critic starts untrained, so the first advantages are noise; PPO steps on them would
    move the actor away from the fit before there is a baseline to judge its returns by. The
    actor's parameters (:func:`actor_parameters`) take no gradient until the fraction of the
    budget done reaches ``fraction`` (read at the start of each rollout, so a resumed run goes
    on with the same schedule).
    """

    def __init__(self, fraction: float, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"critic warmup fraction = {fraction!r} must be in [0, 1)")
        self.fraction = float(fraction)

    def _on_rollout_start(self) -> None:
        done = 1.0 - float(self.model._current_progress_remaining)
        for parameter in actor_parameters(self.model.policy):
            parameter.requires_grad_(done >= self.fraction)

    def _on_step(self) -> bool:
        return True
