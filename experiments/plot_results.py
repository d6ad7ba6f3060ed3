"""The plots of a set of results files (``ascent plot``, ``ascent demo``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ascent_gym.envs.scenario_files import resolve_scenario
from ascent_gym.experiments.plots import (
    plot_error_cdf,
    plot_error_scatter,
    plot_median_episodes,
)
from ascent_gym.experiments.protocol import Suite, fly_episode


def median_index(document: dict[str, Any]) -> int:
    """Index of the episode whose insertion error is the (lower) median."""
    errors = np.array([e["insertion_error_km"] for e in document["episodes"]], dtype=float)
    order = np.argsort(errors, kind="stable")
    return int(document["episodes"][int(order[(len(order) - 1) // 2])]["index"])


def write_plots(documents: list[dict[str, Any]], folder: str | Path) -> list[Path]:
    """Scatter, CDF and median-episode plots of results of one suite, as PNG in ``folder``."""
    folder = Path(folder)
    s = documents[0]["suite"]
    if any(d["suite"] != s for d in documents):
        raise ValueError("plots compare results of one suite; these files mix suites")
    suite = Suite(
        s["scenario"], s["episodes"], s["seed"], s["nominal"], s.get("control_interval_s")
    )
    stem = f"{s['scenario']}__{'nominal' if s['nominal'] else 'dispersed'}{s['episodes']}"
    traces = {d["policy"]: fly_episode(d["policy"], suite, median_index(d)) for d in documents}
    radius = resolve_scenario(s["scenario"]).body.radius_m
    return [
        plot_error_scatter(documents, folder / f"{stem}__errors.png"),
        plot_error_cdf(documents, folder / f"{stem}__cdf.png"),
        plot_median_episodes(
            traces,
            radius,
            folder / f"{stem}__median_episodes.png",
            f"median episode of each policy, {stem}",
        ),
    ]
