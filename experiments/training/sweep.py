"""PPO sweeps on Ray Tune (``ascent sweep ppo``): seeds x a hyperparameter space.

A function trainable runs :func:`ascent_gym.experiments.training.train.train` (one trial = one seed
and
one point of the space, as ``TrainConfig.overrides``), reports the protocol's insertion error
on the selection suite after every evaluation and checkpoints the agent just evaluated (its
safe export: ``policy.pt`` and ``metadata.json``). Each trial asks for ``cpus_per_trial`` cores
(``tune.with_resources``); results and checkpoints land under ``storage`` (Ray Tune's layout:
``STORAGE/NAME/<trial>/``), and the trial's own run directory (curve, run record) under
``STORAGE/NAME/runs/<trial>``.

Space file (YAML, ``safe_load``): top-level hyperparameters of ``agents/hyperparams/ppo.yml``
mapped to a value, or to one of ``{grid: [...]}``, ``{choice: [...]}``,
``{uniform: [lo, hi]}``, ``{loguniform: [lo, hi]}``; ``policy_kwargs`` entries as
``policy_kwargs.KEY``.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ascent_gym.experiments.evaluation.executors import ensure_ray

METRIC = "insertion_error_median_km"
DISTRIBUTIONS = ("grid", "choice", "uniform", "loguniform")


def parse_seeds(text: str) -> list[int]:
    """``"0-7"``, ``"3"`` or ``"0,2,5"`` as a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected e.g. 0-7, 3 or 0,2,5") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds {text!r}: expected non-negative seeds")
    return seeds


def load_space(path: str | Path | None) -> dict[str, Any]:
    """The search space file (see the module docstring), checked; ``{}`` without a file."""
    if path is None:
        return {}
    try:
        space = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: not a readable space file ({err})") from None
    if not isinstance(space, dict):
        raise ValueError(f"{path}: a space file maps hyperparameters to values or ranges")
    for name, value in space.items():
        if isinstance(value, dict):
            if len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
                raise ValueError(f"{path}: {name}: use one of {list(DISTRIBUTIONS)}")
            ((kind, arg),) = value.items()
            if not isinstance(arg, list) or (kind in ("uniform", "loguniform") and len(arg) != 2):
                raise ValueError(
                    f"{path}: {name}: {kind} takes a list"
                    + (" [lo, hi]" if kind in ("uniform", "loguniform") else "")
                )
    return space


def _tune_space(space: dict[str, Any]) -> dict[str, Any]:
    from ray import tune

    makers = {
        "grid": tune.grid_search,
        "choice": tune.choice,
        "uniform": lambda a: tune.uniform(*a),
        "loguniform": lambda a: tune.loguniform(*a),
    }
    out = {}
    for name, value in space.items():
        if isinstance(value, dict):
            ((kind, arg),) = value.items()
            out[name] = makers[kind](arg)
        else:
            out[name] = value
    return out


def overrides_of(params: dict[str, Any]) -> dict[str, Any]:
    """A trial's parameters (less its seed) as ``TrainConfig.overrides``."""
    overrides: dict[str, Any] = {}
    for name, value in params.items():
        if name == "seed":
            continue
        if name.startswith("policy_kwargs."):
            overrides.setdefault("policy_kwargs", {})[name.split(".", 1)[1]] = value
        else:
            overrides[name] = value
    return overrides


def _trainable(params: dict[str, Any]) -> None:
    """One Tune trial: train, reporting and checkpointing after every evaluation."""
    import shutil

    from ray import tune

    from ascent_gym.experiments.training.train import TrainConfig, train

    base = params["_base"]
    context = tune.get_context()
    out = Path(base["runs"]) / context.get_trial_name()

    def report(point: dict[str, Any], agent: Path) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            for name in ("policy.pt", "metadata.json"):
                shutil.copy2(agent / name, tmp)
            metrics = {k: v for k, v in point.items() if v is not None}
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))

    config = TrainConfig(
        agent=base["agent"],
        scenario=base["scenario"],
        timesteps=base["timesteps"],
        seed=int(params["seed"]),
        n_envs=base["n_envs"],
        eval_every=base["eval_every"],
        eval_episodes=base["eval_episodes"],
        out=str(out),
        overrides=overrides_of({k: v for k, v in params.items() if k != "_base"}),
    )
    train(config, report=report)


@dataclass(frozen=True)
class SweepSummary:
    """The sweep's trials and the best one."""

    rows: list[dict[str, Any]]
    best: dict[str, Any]
    path: str

    def table(self) -> str:
        """Trials, best marked, and the spread of the final error over seeds."""
        from ascent_gym.experiments.reports.tables import format_table

        rows = [
            [
                "*" if r is self.best else "",
                r["trial"],
                r["seed"],
                ", ".join(f"{k}={v}" for k, v in r["params"].items()) or "-",
                r["timesteps"],
                f"{r['final_km']:.3f}",
                f"{r['best_km']:.3f}",
            ]
            for r in self.rows
        ]
        finals = sorted(r["final_km"] for r in self.rows)
        spread = (
            f"final median insertion error over {len(finals)} trials: min {finals[0]:.3f}, "
            f"median {finals[len(finals) // 2]:.3f}, max {finals[-1]:.3f} km"
        )
        header = ["best", "trial", "seed", "parameters", "steps", "final (km)", "best (km)"]
        return format_table(header, rows) + "\n\n" + spread + f"\nresults: {self.path}"


def sweep(
    agent: str,
    seeds: list[int],
    *,
    space: dict[str, Any] | None = None,
    storage: str | Path = "runs/sweeps",
    name: str | None = None,
    scenario: str = "falcon9-leo200",
    timesteps: int = 100_000,
    n_envs: int | None = None,
    eval_every: int = 50_000,
    eval_episodes: int = 50,
    cpus_per_trial: int = 1,
    address: str | None = None,
) -> SweepSummary:
    """Run the sweep on Ray Tune (joining ``address`` or a local instance); its summary."""
    ensure_ray(address, None)
    from ray import tune

    storage = Path(storage).resolve()
    name = name or f"{agent}-sweep"
    base = {
        "agent": agent,
        "scenario": scenario,
        "timesteps": timesteps,
        "n_envs": n_envs,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "runs": str(storage / name / "runs"),
    }
    param_space = {"seed": tune.grid_search(list(seeds)), **_tune_space(space or {})}
    param_space["_base"] = base
    tuner = tune.Tuner(
        tune.with_resources(_trainable, {"cpu": cpus_per_trial}),
        param_space=param_space,
        tune_config=tune.TuneConfig(metric=METRIC, mode="min"),
        run_config=tune.RunConfig(
            storage_path=str(storage), name=name, verbose=0, log_to_file=True
        ),
    )
    grid = tuner.fit()
    rows = []
    for result in grid:
        if result.error is not None:
            raise RuntimeError(f"sweep trial {result.path} failed: {result.error}")
        history = result.metrics_dataframe
        params = {k: v for k, v in result.config.items() if k not in ("seed", "_base")}
        rows.append(
            {
                "trial": str(result.metrics.get("trial_id", Path(result.path).name)),
                "seed": result.config["seed"],
                "params": params,
                "timesteps": int(result.metrics["timesteps"]),
                "final_km": float(result.metrics[METRIC]),
                "best_km": float(history[METRIC].min()) if history is not None else math.nan,
                "checkpoint": result.checkpoint.path if result.checkpoint else None,
            }
        )
    rows.sort(key=lambda r: (r["seed"], str(r["params"])))
    best = min(rows, key=lambda r: r["final_km"])
    return SweepSummary(rows, best, str(storage / name))
