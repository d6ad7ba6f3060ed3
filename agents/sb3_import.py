"""Bring a model trained with stable-baselines3 or RL Zoo into the safe agent format.

``ascent import-sb3 MODEL.zip OUT_DIR`` loads an SB3 ``.zip`` (and, if the run used it, its
``VecNormalize`` statistics) and writes the weights-only agent folder of
:mod:`ascent_gym.agents.ppo` (``policy.pt`` + ``metadata.json``), which ``ppo:OUT_DIR``
evaluates without unpickling anything.

**The import itself unpickles.** SB3's ``load`` unpickles parts of the zip, and a
``vecnormalize.pkl`` is a pickle: either can run arbitrary code. Import only files you trust
(your own runs); the folder it writes is then safe to share, because loading it reads tensors
and JSON only.

What can be imported: a PPO or A2C model with SB3's ``MlpPolicy`` (an
:class:`~stable_baselines3.common.policies.ActorCriticPolicy` with the flatten feature
extractor, tanh or ReLU activations, no squashed output), trained on exactly this
environment's observation and action spaces (``Box(-1e4, 1e4, (8,))`` and ``Box(-1, 1, (1,))``,
which do not depend on the scenario) and acting at every control interval. Anything else is
refused with a message saying what differs. Observation normalisation: SB3 divides by
``sqrt(var + epsilon)``; the agent format divides by ``sqrt(var + 1e-8)``, so the stored
variance is ``var + epsilon - 1e-8`` (exact for any epsilon). Without ``VecNormalize`` the
stored statistics are the identity (mean 0, variance 1, clip at the observation bound, which
no observation reaches).

After writing, the folder is loaded as ``ppo:OUT_DIR`` loads it and its actions are compared
with ``model.predict(obs, deterministic=True)`` on observations of the scenario's episodes:
an import that would not act as the model acts is refused.
"""

from __future__ import annotations

import hashlib
import pickle
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO

#: Algorithms whose policy is an ``ActorCriticPolicy`` the agent format can hold.
ALGORITHMS = ("ppo", "a2c")
#: Largest |action difference| accepted between the imported agent and ``model.predict``.
ACTION_TOLERANCE = 1e-5
_RL_ZOO_STATS = "vecnormalize.pkl"


def find_vecnormalize(model_zip: str | Path) -> Path | None:
    """The ``vecnormalize.pkl`` of an RL Zoo or SB3 run next to ``model_zip``, if there is one.

    RL Zoo writes ``LOG/ENV_ID.zip`` (and ``best_model.zip``) with the statistics in
    ``LOG/ENV_ID/vecnormalize.pkl``; a plain SB3 script often saves them beside the model.
    Looked for: ``vecnormalize.pkl`` beside the zip, in the folder named like the zip, or in
    the only sub-folder that has one.
    """
    model_zip = Path(model_zip)
    for candidate in (
        model_zip.parent / _RL_ZOO_STATS,
        model_zip.parent / model_zip.stem / _RL_ZOO_STATS,
    ):
        if candidate.is_file():
            return candidate
    found = sorted(model_zip.parent.glob(f"*/{_RL_ZOO_STATS}"))
    return found[0] if len(found) == 1 else None


def _load_stats(path: Path | None) -> Any:
    """The ``VecNormalize`` object pickled at ``path`` (a trusted file), or None."""
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            stats = pickle.load(f)  # a trusted file: the command says so
    except Exception as err:
        raise ValueError(f"{path}: not a readable VecNormalize file ({err})") from None
    if not hasattr(stats, "norm_obs") or getattr(stats, "obs_rms", None) is None:
        raise ValueError(f"{path}: not a VecNormalize file (no observation statistics)")
    return stats


def _normalisation(stats: Any, path: Path | None, size: int, bound: float) -> dict[str, Any]:
    """Mean, variance (epsilon folded in) and clip of ``VecNormalize`` ``stats`` (or identity)."""
    if stats is None or not stats.norm_obs:
        return {"mean": [0.0] * size, "var": [1.0] * size, "clip": bound}
    rms = stats.obs_rms
    if isinstance(rms, dict):
        raise ValueError(f"{path}: dictionary observations are not this environment's")
    mean = np.asarray(rms.mean, dtype=np.float64)
    var = np.asarray(rms.var, dtype=np.float64) + float(stats.epsilon) - 1e-8
    if mean.shape != (size,) or var.shape != (size,):
        raise ValueError(
            f"{path}: statistics of shape {mean.shape}, the environment observes ({size},)"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var > 0)):
        raise ValueError(f"{path}: non-finite or non-positive statistics")
    clip = float(stats.clip_obs)
    if not (np.isfinite(clip) and clip > 0):
        raise ValueError(f"{path}: clip_obs = {clip!r} must be a positive number")
    return {"mean": mean.tolist(), "var": var.tolist(), "clip": clip}


def _check_policy(model: Any, env: Any, source: Path) -> None:
    """Refuse a model the agent format cannot hold exactly (see the module docstring)."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from ascent_gym.agents.ppo import ACTIVATIONS

    for kind, theirs, ours in (
        ("observation", model.observation_space, env.observation_space),
        ("action", model.action_space, env.action_space),
    ):
        if theirs != ours:
            raise ValueError(
                f"{source}: the model's {kind} space {theirs} is not the environment's {ours}; "
                "only models trained on AscentEnv-v0's own spaces can be imported"
            )
    policy = model.policy
    if type(policy) is not ActorCriticPolicy:
        raise ValueError(
            f"{source}: policy {type(policy).__name__} is not SB3's MlpPolicy (ActorCriticPolicy)"
        )
    if not isinstance(policy.features_extractor, FlattenExtractor):
        raise ValueError(
            f"{source}: feature extractor {type(policy.features_extractor).__name__} is not "
            "the flatten extractor of MlpPolicy"
        )
    if not any(policy.activation_fn is a for a in ACTIVATIONS.values()):
        raise ValueError(
            f"{source}: activation {policy.activation_fn.__name__} is not one of "
            f"{sorted(ACTIVATIONS)}"
        )
    if policy.squash_output:
        raise ValueError(f"{source}: squashed (tanh) outputs are not supported")


def _probe_observations(env: Any, count: int = 4) -> np.ndarray:
    """Observations the model will meet: resets and a few steps of the scenario's episodes."""
    rows = []
    for seed in range(count):
        obs, _ = env.reset(seed=seed)
        rows.append(obs)
        for k in range(5):
            obs, _, terminated, truncated, _ = env.step(np.array([0.4 - 0.2 * k], np.float32))
            rows.append(obs)
            if terminated or truncated:
                break
    rng = np.random.default_rng(0)  # and the neighbourhood, so saturated actions are covered
    spread = np.asarray(rows) + rng.normal(0.0, 0.5, (len(rows), len(rows[0])))
    return np.concatenate([rows, spread]).astype(np.float32)


def import_sb3(
    model_zip: str | Path,
    out: str | Path,
    *,
    scenario: str = DEFAULT_SCENARIO,
    vecnormalize: str | Path | None = "auto",
    algorithm: str = "ppo",
) -> dict[str, Any]:
    """Import an SB3 / RL Zoo model into agent folder ``out``; what was imported.

    Unpickles ``model_zip`` and the statistics file: only for files you trust.

    Parameters
    ----------
    model_zip : path
        The SB3 ``.zip`` (``model.save(...)``, or RL Zoo's ``ENV_ID.zip`` / ``best_model.zip``).
    out : path
        The agent folder to write (``policy.pt`` + ``metadata.json``).
    scenario : str
        The scenario (preset or file) whose environment the spaces are checked against and
        whose episodes give the observations of the action check; recorded in the metadata.
    vecnormalize : path, "auto" or None
        The run's ``VecNormalize`` statistics; ``"auto"`` looks for them as
        :func:`find_vecnormalize` does; ``None`` imports without normalisation.
    algorithm : str
        ``"ppo"`` or ``"a2c"``, the SB3 class that loads the zip.

    Returns
    -------
    dict
        ``folder``, ``vecnormalize`` (the file used, or None), ``max_action_difference`` (the
        largest |action - model.predict| over the check's observations) and ``checked``
        (their number).

    Raises
    ------
    ValueError
        If the file cannot be loaded, the spaces or the policy do not fit, or the written
        agent does not act as the model does.
    """
    import gymnasium as gym
    import stable_baselines3
    from stable_baselines3 import A2C, PPO

    import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
    from ascent_gym.agents.ppo import PPOAgent, export_agent
    from ascent_gym.envs.task.codec import OBSERVATION_BOUND
    from ascent_gym.envs.task.reward import REWARD_REVISION

    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; algorithms: {list(ALGORITHMS)}")
    source = Path(model_zip)
    if not source.is_file():
        raise ValueError(f"{source}: no such model file")
    stats = find_vecnormalize(source) if vecnormalize == "auto" else vecnormalize
    stats = None if stats is None else Path(stats)
    if stats is not None and not stats.is_file():
        raise ValueError(f"{stats}: no such VecNormalize file")
    try:
        model = {"ppo": PPO, "a2c": A2C}[algorithm].load(source, device="cpu")
    except Exception as err:  # whatever SB3 raises on a file that is not its model
        raise ValueError(
            f"{source}: cannot be loaded as an SB3 {algorithm.upper()} model "
            f"({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})"
        ) from None
    env = gym.make("AscentEnv-v0", scenario=scenario).unwrapped
    _check_policy(model, env, source)
    size = int(env.observation_space.shape[0])
    loaded = _load_stats(stats)
    norm = _normalisation(loaded, stats, size, OBSERVATION_BOUND)
    record = {
        "imported_from": {
            "file": source.name,
            "sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
            "algorithm": algorithm,
            "vecnormalize": None if stats is None else stats.name,
            "stable_baselines3": stable_baselines3.__version__,
        },
        "scenario": scenario,
        "reward_revision": REWARD_REVISION,
    }
    net_arch = model.policy.net_arch
    if isinstance(net_arch, dict) and net_arch.get("pi") == net_arch.get("vf"):
        net_arch = list(net_arch["pi"])  # the same networks, said as a list
    original, model.policy.net_arch = model.policy.net_arch, net_arch

    def write(folder: str | Path) -> Path:
        return export_agent(
            model,
            folder,
            obs_mean=np.asarray(norm["mean"]),
            obs_var=np.asarray(norm["var"]),
            clip_obs=norm["clip"],
            residual_scale=None,
            record=record,
        )

    try:
        with tempfile.TemporaryDirectory() as scratch:  # checked before OUT is touched
            agent = PPOAgent(write(scratch), env, batched=True)
        observations = _probe_observations(env)
        inputs = observations if loaded is None else loaded.normalize_obs(observations)
        expected, _ = model.predict(np.asarray(inputs, np.float32), deterministic=True)
        difference = float(np.max(np.abs(agent(observations) - expected)))
        if not difference <= ACTION_TOLERANCE:
            raise ValueError(
                f"{source}: the imported agent's actions differ from model.predict by "
                f"{difference:.3g} (> {ACTION_TOLERANCE:g}); not imported"
            )
        folder = write(out)
    finally:
        model.policy.net_arch = original
    return {
        "folder": folder,
        "vecnormalize": stats,
        "max_action_difference": difference,
        "checked": len(observations),
    }
