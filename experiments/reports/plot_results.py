"""The plots of a set of results files (``ascent plot``, ``ascent demo``)."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ascent_gym.experiments.evaluation.flights import trace_episode
from ascent_gym.experiments.evaluation.identity import fingerprint, short
from ascent_gym.experiments.evaluation.suite import (
    TASK_3D,
    Suite,
    resolve_suite_scenario,
    suite_identity,
)
from ascent_gym.experiments.reports.plots import (
    plot_error_cdf,
    plot_error_scatter,
    plot_median_episodes,
    suite_title,
)


def median_index(document: dict[str, Any]) -> int:
    """Index of the episode whose insertion error is the (lower) median."""
    errors = np.array([e["insertion_error_km"] for e in document["episodes"]], dtype=float)
    order = np.argsort(errors, kind="stable")
    return int(document["episodes"][int(order[(len(order) - 1) // 2])]["index"])


def write_plots(
    documents: list[dict[str, Any]], folder: str | Path, stem: str | None = None
) -> list[Path]:
    """Scatter, CDF and median-episode plots of results of one suite, as PNG in ``folder``.

    File names are ``STEM__errors.png``, ``STEM__cdf.png`` and ``STEM__median_episodes.png``;
    the default stem is ``SCENARIO__{dispersed|nominal}N__FINGERPRINT`` (sanitised, so no
    file lands outside ``folder`` and suites that differ never overwrite each other's plots).
    The median episodes are flown again, so the suite must still resolve to the documents'
    fingerprint (an edited scenario file would fly other episodes than the ones plotted). A
    3-D suite gets the first two only: its steps report no downrange angle to plot against.

    Raises
    ------
    ValueError
        If the documents mix fingerprints, or the suite no longer resolves to theirs.
    """
    from ascent_gym.experiments.evaluation.results_files import scenario_label
    from ascent_gym.experiments.reports.leaderboard import source

    folder = Path(folder)
    s = documents[0]["suite"]
    fp = s["fingerprint"]
    mixed = next((d for d in documents if d["suite"]["fingerprint"] != fp), None)
    if mixed is not None:
        raise ValueError(
            f"plots compare results of one suite; {source(documents[0])} and {source(mixed)} "
            f"have different fingerprints ({short(fp)} vs {short(mixed['suite']['fingerprint'])})"
        )
    known = {f.name for f in fields(Suite)}
    suite = Suite(**{k: v for k, v in s.items() if k in known})
    now = fingerprint(suite_identity(suite)[0])
    if now != fp:
        raise ValueError(
            f"{source(documents[0])}: scenario {s['scenario']!r} now resolves to fingerprint "
            f"{short(now)}, not the file's {short(fp)} (edited since?); its median episodes "
            "cannot be flown again"
        )
    kind = "dispersed" if s["dispersions"] else "nominal"
    stem = stem or f"{scenario_label(s['scenario'])}__{kind}{s['episodes']}__{short(fp)}"
    errors = [
        plot_error_scatter(documents, folder / f"{stem}__errors.png"),
        plot_error_cdf(documents, folder / f"{stem}__cdf.png"),
    ]
    if suite.task == TASK_3D:
        return errors
    traces = {d["policy"]: trace_episode(d["policy"], suite, median_index(d)) for d in documents}
    radius = resolve_suite_scenario(s["scenario"]).body.radius_m
    return [
        *errors,
        plot_median_episodes(
            traces,
            radius,
            folder / f"{stem}__median_episodes.png",
            "Median episode of each policy (by insertion error)\n" + suite_title(documents[0]),
        ),
    ]
