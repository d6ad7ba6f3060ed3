"""PPO agents as policies: export a trained SB3 model safely, load it without running its code.

An agent directory holds ``policy.pt`` (the actor-critic ``state_dict``, tensors only) and
``metadata.json`` (the architecture, the observation-normalisation statistics, the residual
base policy if any, and the training record). Loading reads the JSON, builds the architecture
it names and loads the weights with ``torch.load(weights_only=True)``: nothing from the files is
unpickled as code (SB3's own ``PPO.load`` unpickles objects, which executes code from an
untrusted file). Weights that do not fit the architecture are rejected with a clear message.

Both files are bounded before anything is read or allocated, so a hostile or broken folder
fails with one ``ValueError`` line instead of exhausting memory: each must be a regular file
(a ``policy.pt`` linked to ``/dev/zero`` is refused), ``metadata.json`` at most
:data:`MAX_METADATA_BYTES` and ``policy.pt`` at most :data:`MAX_WEIGHTS_BYTES`; the architecture
in ``metadata.json`` is checked (at most :data:`MAX_LAYERS` hidden layers of at most
:data:`MAX_LAYER_WIDTH` units, at most :data:`MAX_PARAMETERS` parameters) before the network is
built. The shipped agents (two layers of 64, about 10 000 parameters, 44 kB) are far inside.
"""

from __future__ import annotations

import io
import itertools
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from ascent_gym.agents.action_hold import DecisionClock, HoldSchedule, yaw_authority_action
from ascent_gym.agents.history import ObservationHistory, check_frames
from ascent_gym.agents.registry import task_name
from ascent_gym.agents.residual import RESIDUAL_BASES, residual_action, residual_base
from ascent_gym.baselines.policy import check_mask, task_of
from ascent_gym.envs.shells.ascent3d import action_space_3d, observation_space_3d
from ascent_gym.envs.shells.spaces import action_space, observation_space
from ascent_gym.envs.task.files import read_bounded, write_bytes_atomic, write_json_atomic
from ascent_gym.envs.task.task import AscentTask

FORMAT = "ascent-gym-ppo-1"
#: Rows per network call when acting (see :meth:`PPOAgent._network`).
NETWORK_BLOCK = 64
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
#: Largest ``metadata.json`` read, bytes (the shipped ones are about 4 kB with their record).
MAX_METADATA_BYTES = 1 << 20
#: Largest ``policy.pt`` read, bytes (64 MiB: 16 M float32 parameters plus the archive's own).
MAX_WEIGHTS_BYTES = 64 << 20
#: Most hidden layers per network, units per layer and parameters an agent may declare.
MAX_LAYERS = 16
MAX_LAYER_WIDTH = 4096
MAX_PARAMETERS = 16_000_000


def _read_bounded(path: Path, limit: int) -> bytes:
    """:func:`~ascent_gym.envs.physics.validation.read_bounded`, the error naming ``path``."""
    try:
        return read_bounded(path, limit)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def read_agent_files(folder: str | Path) -> tuple[str, bytes]:
    """``metadata.json`` (text) and ``policy.pt`` (bytes) of an agent folder, size-checked.

    Raises
    ------
    ValueError
        If either is missing, not a regular file, over its limit (:data:`MAX_METADATA_BYTES`,
        :data:`MAX_WEIGHTS_BYTES`) or the metadata is not UTF-8; the message names the file.
    """
    folder = Path(folder)
    raw = _read_bounded(folder / "metadata.json", MAX_METADATA_BYTES)
    try:
        metadata_json = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{folder}/metadata.json: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset "
            f"{err.start})"
        ) from None
    return metadata_json, _read_bounded(folder / "policy.pt", MAX_WEIGHTS_BYTES)


def _layer_sizes(value: Any, where: str) -> list[int]:
    if not isinstance(value, list) or len(value) > MAX_LAYERS:
        raise ValueError(f"{where} must be a list of at most {MAX_LAYERS} layer sizes")
    for width in value:
        if (
            isinstance(width, bool)
            or not isinstance(width, int)
            or not 1 <= width <= MAX_LAYER_WIDTH
        ):
            raise ValueError(
                f"{where}: layer size {width!r} is not an integer in [1, {MAX_LAYER_WIDTH}]"
            )
    return value


def check_architecture(arch: Any, folder: str) -> int:
    """Refuse an architecture that is malformed or too large, before anything is allocated.

    ``net_arch`` is SB3's form: a list of hidden sizes shared by actor and critic, or
    ``{"pi": [...], "vf": [...]}``. The parameter count is the two MLPs' weights and biases
    plus the action head, value head and log-std.

    Returns
    -------
    int
        The parameter count (an upper bound: gSDE's log-std counted at its largest).

    Raises
    ------
    ValueError
        Naming the folder and the field.
    """
    if not isinstance(arch, dict):
        raise ValueError(f"{folder}: metadata.json 'architecture' must be an object")
    sizes = {}
    for key in ("observation_size", "action_size"):
        value = arch.get(key)
        if (
            isinstance(value, bool)
            or not isinstance(value, int)
            or not 1 <= value <= MAX_LAYER_WIDTH
        ):
            raise ValueError(
                f"{folder}: architecture.{key} = {value!r} is not an integer in "
                f"[1, {MAX_LAYER_WIDTH}]"
            )
        sizes[key] = value
    net = arch.get("net_arch")
    if isinstance(net, dict):
        if set(net) - {"pi", "vf"}:
            raise ValueError(f"{folder}: architecture.net_arch keys must be 'pi' and 'vf'")
        pi = _layer_sizes(net.get("pi", []), f"{folder}: architecture.net_arch.pi")
        vf = _layer_sizes(net.get("vf", []), f"{folder}: architecture.net_arch.vf")
    else:
        pi = vf = _layer_sizes(net, f"{folder}: architecture.net_arch")
    n_obs, n_act = sizes["observation_size"], sizes["action_size"]

    def mlp(layers: list[int], out: int) -> int:
        widths = [n_obs, *layers, out]
        return sum((a + 1) * b for a, b in itertools.pairwise(widths))

    # heads are in mlp(); log-std is at most latent x actions (gSDE)
    parameters = mlp(pi, n_act) + mlp(vf, 1) + n_act * (pi[-1] if pi else n_obs)
    if parameters > MAX_PARAMETERS:
        raise ValueError(
            f"{folder}: architecture {net!r} has {parameters} parameters, more than the "
            f"{MAX_PARAMETERS} allowed"
        )
    return parameters


def _load_failure(err: Exception) -> str:
    """One line on why ``torch.load(weights_only=True)`` refused a file (torch's is a page)."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", " ".join(str(err).split()))
    found = re.search(r"Unsupported global: GLOBAL (\S+)", text)
    if found:
        return f"it pickles {found.group(1)}, code that is never run"
    found = re.search(r"WeightsUnpickler error: (.*?)(?: Check the documentation|$)", text)
    cause = found.group(1) if found else text
    return (cause[:157] + "...") if len(cause) > 160 else (cause or type(err).__name__)


def _first_cause(err: Exception) -> str:
    """The first specific line of ``load_state_dict``'s report (its first line is a header)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    specific = [
        line for line in lines[1:] if line.startswith(("size mismatch", "Missing", "Unexp"))
    ]
    line = (specific or lines or [type(err).__name__])[0]
    return line if len(line) <= 200 else line[:197] + "..."


def _check_normalization(norm: Any, size: int, folder: str) -> None:
    if not isinstance(norm, dict):
        raise ValueError(f"{folder}: metadata.json 'normalization' must be an object")
    for key in ("mean", "var"):
        value = norm.get(key)
        if (
            not isinstance(value, list)
            or len(value) != size
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
            or not all(math.isfinite(x) for x in value)
        ):
            raise ValueError(f"{folder}: normalization.{key} must be {size} finite numbers")
    if any(x < 0 for x in norm["var"]):
        raise ValueError(f"{folder}: normalization.var must not be negative")
    clip = norm.get("clip")
    if (
        isinstance(clip, bool)
        or not isinstance(clip, int | float)
        or not clip > 0
        or not math.isfinite(clip)
    ):
        raise ValueError(f"{folder}: normalization.clip = {clip!r} must be a positive number")


def task_spaces(task: Any) -> tuple[Any, Any]:
    """The observation and action spaces of one env of ``task``'s kind (planar or 3-D).

    An agent is checked against them, so a planar agent refuses the 3-D task and the other
    way round (their observation sizes differ: 8 and 11).
    """
    if task_name(task) == "ascent3d":
        return observation_space_3d(), action_space_3d()
    return observation_space(), action_space()


def export_agent(
    model: Any,
    folder: str | Path,
    *,
    obs_mean: np.ndarray,
    obs_var: np.ndarray,
    clip_obs: float,
    residual_scale: float | None,
    residual_window_s: float | None = None,
    decision_interval_s: float | None = None,
    record: dict[str, Any] | None = None,
    fine_decisions: dict[str, float] | None = None,
    residual_base: str | None = None,
    yaw_authority_rad: float | None = None,
    observation_history: int = 1,
) -> Path:
    """Write ``policy.pt`` and ``metadata.json`` of an SB3 PPO ``model`` (atomically).

    ``residual_base`` names the guidance a residual corrects; None (the key left out) means
    the mass-law, as for the agents written before there was a choice. ``yaw_authority_rad``
    is the yaw a 3-D agent's full yaw output commands; None (the key left out) means the
    env's yaw limit, so the agents written before the setting read as they were trained.
    ``observation_history`` is the number of decision observations the network reads
    (:mod:`ascent_gym.agents.history`); 1 (the key left out) is the observation alone.
    """
    policy = model.policy
    activation = next(k for k, v in ACTIVATIONS.items() if policy.activation_fn is v)
    metadata = {
        "format": FORMAT,
        "architecture": {
            "net_arch": policy.net_arch,
            "activation": activation,
            "observation_size": int(policy.observation_space.shape[0]),
            "action_size": int(policy.action_space.shape[0]),
            "use_sde": bool(policy.use_sde),
        },
        "normalization": {
            "mean": [float(x) for x in obs_mean],
            "var": [float(x) for x in obs_var],
            "clip": float(clip_obs),
        },
        "residual_scale": residual_scale,
        "residual_window_s": residual_window_s,
        "decision_interval_s": decision_interval_s,
        "fine_decisions": fine_decisions,
        "record": record or {},
    }
    if residual_base is not None:
        metadata["residual_base"] = residual_base
    if yaw_authority_rad is not None:
        metadata["yaw_authority_rad"] = float(yaw_authority_rad)
    if check_frames(observation_history, str(folder)) > 1:
        metadata["observation_history"] = observation_history
    folder = Path(folder)
    buffer = io.BytesIO()
    torch.save(policy.state_dict(), buffer)
    write_bytes_atomic(folder / "policy.pt", buffer.getvalue())
    write_json_atomic(folder / "metadata.json", metadata)
    return folder


class PPOAgent:
    """A loaded agent as a policy (``batched`` like every policy; deterministic actions)."""

    def __init__(self, folder: str | Path, task: Any, *, batched: bool = False) -> None:
        folder = Path(folder)
        metadata_json, weights = read_agent_files(folder)
        self._load(metadata_json, io.BytesIO(weights), task_of(task), batched, str(folder))

    @classmethod
    def from_contents(
        cls, metadata_json: str, weights: bytes, task: Any, *, batched: bool = False, label: str
    ) -> PPOAgent:
        """The agent from its two files' contents (how workers get it: no files written).

        The same checks as loading a folder; ``label`` stands for the folder in messages.
        """
        if len(metadata_json) > MAX_METADATA_BYTES or len(weights) > MAX_WEIGHTS_BYTES:
            raise ValueError(f"{label}: agent files over their size limits")
        agent = cls.__new__(cls)
        agent._load(metadata_json, io.BytesIO(weights), task_of(task), batched, label)
        return agent

    def _load(
        self,
        metadata_json: str,
        weights: Path | io.BytesIO,
        task: AscentTask,
        batched: bool,
        folder: str,
    ) -> None:
        try:
            metadata = json.loads(metadata_json)
        except json.JSONDecodeError as err:
            raise ValueError(f"{folder}: no readable metadata.json ({err})") from None
        except (ValueError, RecursionError) as err:  # a huge integer, absurd nesting
            kind = "nested too deeply" if isinstance(err, RecursionError) else "a huge number"
            raise ValueError(f"{folder}: no readable metadata.json ({kind})") from None
        if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
            raise ValueError(f"{folder}: metadata.json is not an {FORMAT} agent description")
        arch = metadata.get("architecture")
        check_architecture(arch, folder)
        if arch.get("activation") not in ACTIVATIONS:
            raise ValueError(f"{folder}: unknown activation {arch.get('activation')!r}")
        obs_space, act_space = task_spaces(task)
        frames = check_frames(metadata.get("observation_history", 1), folder)
        size = frames * obs_space.shape[0]
        if arch.get("observation_size") != size:
            history = f" ({frames} decisions of {obs_space.shape[0]})" if frames > 1 else ""
            raise ValueError(
                f"{folder}: agent expects {arch.get('observation_size')} "
                f"observations, the environment gives {size}{history}"
            )
        if arch.get("action_size") != act_space.shape[0]:
            raise ValueError(
                f"{folder}: agent gives {arch.get('action_size')} actions, the environment "
                f"takes {act_space.shape[0]}"
            )
        _check_normalization(metadata.get("normalization"), size, folder)
        self.history = ObservationHistory(frames, obs_space.shape[0]) if frames > 1 else None
        network_space = (
            obs_space if frames == 1 else gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        )
        self.policy = ActorCriticPolicy(
            network_space,
            act_space,
            lambda _: 0.0,
            net_arch=arch["net_arch"],
            activation_fn=ACTIVATIONS[arch["activation"]],
            # gSDE only changes the exploration noise (log_std's shape); actions are the mean
            use_sde=bool(arch.get("use_sde", False)),
        )
        try:
            state = torch.load(weights, weights_only=True, map_location="cpu")
        except Exception as err:  # any failure: a corrupt or untrusted (pickled-code) file
            raise ValueError(
                f"{folder}/policy.pt: not a weights-only tensor file ({_load_failure(err)})"
            ) from None
        try:
            self.policy.load_state_dict(state)
        except (RuntimeError, TypeError, AttributeError) as err:
            raise ValueError(
                f"{folder}/policy.pt: weights do not fit the architecture "
                f"{arch}: {_first_cause(err)}"
            ) from None
        self.policy.eval()
        norm = metadata["normalization"]
        self.mean = np.asarray(norm["mean"], dtype=np.float32)
        self.std = np.sqrt(np.asarray(norm["var"], dtype=np.float32) + 1e-8)
        self.clip = float(norm["clip"])
        self.residual_scale = metadata.get("residual_scale")
        self.batched = batched
        self.base = None
        if self.residual_scale is not None:
            window = metadata.get("residual_window_s")
            for name, value in (("residual_scale", self.residual_scale), ("window", window)):
                if value is not None and not (
                    isinstance(value, int | float) and math.isfinite(value) and value > 0
                ):
                    raise ValueError(f"{folder}: {name} must be a positive number")
            self.window_s = math.inf if window is None else float(window)
            base = metadata.get("residual_base", "mass-law")
            if base not in RESIDUAL_BASES:
                raise ValueError(f"{folder}: residual_base {base!r} is not one of {RESIDUAL_BASES}")
            self.base = residual_base(base, task, batched=True)
        interval = metadata.get("decision_interval_s")
        try:
            self.clock = (
                DecisionClock(
                    HoldSchedule(interval, **(metadata.get("fine_decisions") or {})), task.codec
                )
                if interval is not None
                else None
            )
        except (TypeError, ValueError) as err:
            raise ValueError(f"{folder}: bad decision schedule ({err})") from None
        self._held: np.ndarray | None = None
        self.action_size = int(act_space.shape[0])
        self.yaw_authority_rad = metadata.get("yaw_authority_rad")
        self.yaw_limit_rad = float(getattr(task.config, "yaw_limit_rad", math.nan))
        if self.yaw_authority_rad is not None:
            yaw = self.yaw_authority_rad
            if (
                self.action_size != 2
                or isinstance(yaw, bool)
                or not isinstance(yaw, int | float)
                or not 0 < yaw <= self.yaw_limit_rad
            ):
                raise ValueError(
                    f"{folder}: yaw_authority_rad = {yaw!r} must be a number in (0, the 3-D "
                    f"task's yaw limit {self.yaw_limit_rad!r}]"
                )
        self.codec = task.codec
        self.metadata = metadata

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Reset the rows in ``mask`` (every row for None): base guidance, clock, history."""
        if self.base is None and self.clock is None and self.history is None:
            check_mask(mask)  # no memory to reset: the mask is still checked
        if self.history is not None:
            self.history.reset(mask)
        if self.base is not None:
            self.base.reset(mask)
        if self.clock is not None:
            self.clock.reset(mask)

    def _network(self, normed: np.ndarray) -> np.ndarray:
        """The policy mean for each row, in padded blocks of :data:`NETWORK_BLOCK` rows.

        A matrix product's rounding depends on its shape (enough to move an insertion by
        decimetres between batch sizes), so every row goes through a network call of the same
        shape, whatever batch or chunk it is flown in.
        """
        n = normed.shape[0]
        blocks = -(-n // NETWORK_BLOCK)
        padded = np.zeros((blocks * NETWORK_BLOCK, normed.shape[1]), dtype=np.float32)
        padded[:n] = normed
        with torch.no_grad():
            out = [
                self.policy._predict(torch.as_tensor(block), deterministic=True).numpy()
                for block in np.split(padded, blocks)
            ]
        return np.concatenate(out)[:n]

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Deterministic action(s) for the observation(s)."""
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        due = None if self.clock is None else self.clock.due(obs)
        base = active = None
        if self.base is not None:
            base = self.base(obs)
            active = (self.base.time_to_go_s < self.window_s)[:, None]
        seen = obs
        if self.history is not None:
            # updated where training's SB3 saw an observation (agents/history.py)
            rows = np.ones(obs.shape[0], dtype=bool) if due is None else due
            seen = self.history.push(obs, rows if active is None else rows & active[:, 0])
        normed = np.clip((seen - self.mean) / self.std, -self.clip, self.clip)
        action = np.clip(self._network(normed), -1.0, 1.0)
        if due is not None:  # hold the last decision between decision instants
            if self._held is None or self._held.shape != action.shape:
                self._held = action
            self._held = np.where(due[:, None], action, self._held)
            action = self._held
        # the agent's yaw output spans its authority, as in training (agents/action_hold.py)
        action = yaw_authority_action(action, self.yaw_authority_rad, self.yaw_limit_rad)
        if base is not None:
            # The residual acts only in its window (agents/residual.py), as in training.
            action = residual_action(base, np.where(active, action, 0.0), self.residual_scale)
        action = action.astype(np.float32)
        size = self.action_size
        return action.reshape(-1, size) if self.batched else action.reshape(size)
